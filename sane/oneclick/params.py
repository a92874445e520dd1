"""One-click settings and class size priors, in one place so every tuning value of the tool is
documented, recorded and overridable (the platform exposes ``OneClickParams`` to users).

Every default is a physical quantity, not a value fitted to a frame: the growing radius follows
the scanner's beam spacing, the extents follow the largest road users, the priors are typical
KITTI object sizes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

from sane.errors import InputError


@dataclass
class OneClickParams:
    """Parameters of ``one_click``; every field has a documented default."""

    # --- region growing -------------------------------------------------------------------------
    radius: float = 0.45
    """Growing radius (m) near the sensor: SAnE's neighbour distance; gaps between parked cars and
    between a car and a wall are usually wider."""
    radius_per_metre: float = 0.02
    """The radius is max(radius, radius_per_metre * range): a 64-beam scanner's rings are ~0.4 deg
    apart, so a far car's scan lines lie 0.007 m per metre of range apart (0.35 m at 50 m, more
    where a ring misses) and a fixed radius breaks sparse far cars into pieces."""
    ring_gap_factor: float = 1.5
    """... and at least this many of the frame's ring spacings per metre (``scanner``: read from
    the points): a 32-beam scanner's rings lie three times further apart than a 64-beam one's, and
    a radius set for the 64 beams breaks its objects into rings. 0 turns the scanner's share off."""
    max_radius: float = 0.9
    """Upper bound of the range-dependent radius (m)."""
    max_extent: float = 9.0
    """Largest bird's-eye distance (m) from the click a cluster may reach (half a long truck)."""
    min_points: int = 5
    """Fewest points a cluster needs to be an object; fewer is "no object here"."""
    seed_radius: float = 1.0
    """Foreground points within this distance (m) of the click seed the growing."""
    seed_decay: float = 0.5
    """Seed groups are ranked by size * exp(-distance / seed_decay) (m): a lone point seen through a
    window loses to the car body 0.6 m away, a person next to the clicked one loses to it."""
    grow_z_scale: float = 1.0
    """Heights are multiplied by this in the growing space (a frame-context setting): below 1 it
    bridges the vertical gaps between scan rings more readily than horizontal gaps."""
    grow_min_height: float = 0.3
    """Only foreground higher than this (m) above the ground carries the growing: kerbs, grass
    and road bumps are what most often glue an object to its surroundings."""
    snap_radius: float = 2.5
    """When the seed group holds fewer than ``snap_min_points`` points (the click hit a lone point
    seen through a window, or a fragment of a sparse far car), the groups coming this close (m,
    bird's-eye) to the click compete, ranked by size and by how well they cross the click's line
    of sight in front of it (the face the click was seen through): half a car's length."""
    snap_min_points: int = 10
    """Seed groups smaller than this trigger the snap search."""
    voxel: float = 0.12
    """Voxel (m) of the growing graph: near cars hold thousands of points, their voxels a few
    hundred, with no effect on which points connect at a 0.45 m radius."""
    mode: str = "grow"
    """``grow`` (region growing by radius search) or ``dbscan`` (local DBSCAN, for comparison)."""
    dbscan_eps: float = 0.45
    """DBSCAN neighbourhood (m) in bird's-eye view, as SAnE/Latte."""
    dbscan_min_samples: int = 10
    """DBSCAN core-point threshold; Latte's 30 loses sparse far objects altogether."""

    # --- splitting merged clusters ----------------------------------------------------------------
    split_oversize: bool = True
    """Cut a cluster larger than any plausible object of its kind with a smaller radius."""
    split_factor: float = 0.7
    """Radius multiplier of each splitting round."""
    min_split_radius: float = 0.15
    """Smallest radius splitting tries (m)."""
    merge_pieces: bool = True
    """Add the foreground lying where the fitted object may hide (behind its seen faces, up to its
    class size, where the scanner did not see through) and fit again: sparse far cars and dark
    cars fall into pieces the growing radius does not bridge."""
    complete_factor: float = 2.0
    """A vehicle cluster shorter than its class's smallest member is grown again at this many
    times the radius (``click._complete_vehicle``): a dark or sparse car returns only some of its
    body (bumper, lights, a roof line) and falls into pieces further apart than scan lines. The
    wider cluster is kept only while it is still one vehicle of that class (see the next three);
    1 or less turns the second growth off."""
    complete_max_radius: float = 1.2
    """Largest radius (m) of the second growth: under the gap between two parked cars."""
    complete_top_margin: float = 0.3
    """Metres the wider cluster's top may rise above the piece's: a hedge or a tree behind the
    car is taller than it, and is not added."""
    complete_min_share: float = 0.5
    """The wider cluster is kept only when it adds at least this share of the piece's points: a
    missing part of the body, not a stray point or two that would only jolt the fit."""
    drop_structures: bool = True
    """Drop a straight vertical sheet (fence, wall, hedge) that stands behind the rest of the
    cluster, as seen from the sensor, and runs on past it: no face of the object (see
    ``structure``)."""
    sheet_rough_tol: float = 0.25
    """When no flat sheet is found, one is sought again with this looser tolerance (m) from its
    line: a hedge's scanned surface is leaves at different depths, 0.4-0.5 m thick, not a wall's
    plane. 0 (or at most the flat tolerance, 0.12 m) turns the second search off."""
    sheet_tall_above: float = 0.8
    """A sheet behind the rest whose top stands this far (m) above the rest's top is dropped even
    where the frame's foreground does not carry it on past the cluster: no vehicle face stands
    behind the rest of the same vehicle and a metre above it (a solid body hides its own far
    side), so it is a hedge or a wall the car was parked beside. 0 turns it off."""
    sheet_not_piece: bool = True
    """The pieces added where the fitted object may hide (``merge_pieces``) leave out what lies
    on the line of a sheet dropped from the cluster: the rest of the hedge or wall beside the
    car, which the reach region crosses, is no part of it."""
    ground_disc: float = 3.0
    """Metres around a cluster's footprint where the ground map's low envelope is taken; the map
    under the object is capped a little above it (see ``localground``: a far vehicle's underside
    lifts the map). 0 turns the cap off."""
    ground_floor_quantile: float = 10.0
    """Percentile of the map's heights in that disc taken as its low envelope."""
    ground_cap_above: float = 0.45
    """Metres above the low envelope the map may rise under the object: a kerb (0.15 m) and a
    gentle slope across the disc; a lifted map runs 0.5-0.8 m up."""
    drop_poles: bool = True
    """Drop a pole (and its sign) from a person-sized cluster: a narrow column reaching above any
    person's head (see ``people.pole_mask``)."""
    split_people: bool = True
    """Split a person-sized cluster whose top (heads) falls into several separate groups."""

    # --- box fitting ----------------------------------------------------------------------------
    criterion: str = "closeness+area"
    """L-shape criterion: ``closeness``, ``variance`` or ``area`` (Zhang et al. 2017), or a sum of
    them joined by ``+``, each scaled to [0, 1] over the candidate angles. Closeness alone follows
    a rounded bumper on end-on cars, area alone is pulled by a few stray points; the sum is not."""
    angle_step_deg: float = 2.0
    """Coarse heading search step; the best angle is then refined eight times finer."""
    fit_max_points: int = 400
    """The heading search scores at most this many points (thinned evenly on a bird's-eye grid);
    the box's sides then come from every point."""
    use_size_priors: bool = True
    """Extend a box whose far side was not seen to its class's typical size, keeping the seen side
    fixed; the line-of-sight test stops the extension where the scanner saw through."""
    min_height_above_ground: float = 0.3
    """Points lower than this (m) above the ground are left out of the footprint fit: wheels,
    kerbs and ground spill blur the outline."""
    fit_thin_cell: float = 0.05
    """The finest bird's-eye grid cell (m) the heading search thins points on (see
    ``fit_max_points``); the cell doubles until few enough points remain."""
    outline_band: float = 0.6
    """Share of the object's height below which its outline is taken (its side panels, below the
    windows and the mirrors)."""
    outline_az_deg: float = 0.4
    """Azimuth bin (deg) of the outline, a few of the scanner's columns: the first return of each
    bin is an outline point."""
    outline_min_points: int = 15
    """With fewer outline points the heading comes from all points (a sparse far car)."""
    outline_criterion: str = "variance"
    """L-shape criterion of the outline's heading (as ``criterion``): thin edges, since the
    outline is one scan surface, not a cloud."""
    mirror_band: float = 0.6
    """Share of a vehicle's height below which its footprint is taken: side mirrors stick out
    0.15-0.25 m at about two thirds of a car's height and reference boxes leave them out."""
    mirror_min_points: int = 20
    """Points the band below the mirrors needs to set the footprint."""
    mirror_keep: float = 0.7
    """... and the share of each axis's full extent it must show (else that axis keeps the bounds
    of every point: a sparse far car whose low rings were missed)."""
    top_gap: float = 0.3
    """An empty height band this tall (m) separates the body from what is above it (a branch or a
    sign the cluster touched must not set the object's top, nor its class)."""
    top_gap_per_metre: float = 0.0105
    """... wider far away: the band is max(top_gap, top_gap_per_metre * range), since scan lines
    lie 0.007 m per metre of range apart."""
    person_top_span: float = 0.7
    """A cluster whose top quarter (head, shoulders) is narrower than this (m) may be a person
    (``guess_class``)."""
    truck_min_top: float = 1.9
    """A cluster longer than a car is a van or a truck only when it stands taller than this (m,
    a car's 1.4-1.7 m and a margin): a long cluster no taller than a car is cars touching (parked
    in a row), to be split, not one truck."""
    vehicle_class_bias: dict[str, float] = field(default_factory=lambda: {"Car": 0.0, "Van": 1.0, "Truck": 2.0})
    """Cost added per vehicle class when the fit picks which vehicle an unknown one is: a small
    preference for the common vehicle when two explain the points equally well."""

    person_centre_from_mean: bool = True
    """A pedestrian's box is centred on the mean of its points (moved ``person_centre_behind``
    away from the sensor), at its class size: a rectangle grown from a person's seen outline
    lands a quarter of a metre off."""
    person_centre_behind: float = 0.05
    """Metres behind the points' mean, along the line of sight, where a person's centre lies: the
    scanner sees the near half of a body about 0.3 m deep, densest where it faces the sensor."""
    refit_faceless_length: float = 2.5
    """A box the user asks to re-fit that is no longer than this (m), over points that spread no
    farther, is a person, a rider or something as small: its points show no faces a rectangle fit
    could take a heading from (the tracker's ``heading_min_length`` says the same), so the re-fit
    keeps the box's heading and size and only centres it on the points (as ``person_centre_from_mean``)
    and sets its height. On KITTI object + object_extra, boxes perturbed from the reference
    (``scripts/refit_check.py``): the rectangle fit took pedestrians from BEV IoU 0.64 to 0.45,
    this takes them to 0.73 (cyclists 0.35 to 0.49 and 0.69). 0 turns it off."""
    refit_faceless_width: float = 1.2
    """... and no wider than this (m): a person or a bike, where a small car's 1.6 m front is a face."""

    # --- heading direction (which end is the front; see ``heading``) ----------------------------
    heading_from_shape: bool = True
    """Pick a vehicle's front from its height profile (lower end: bonnet or cab), else from the
    traffic side; off, every box faces the sensor's +x half (the old behaviour)."""
    heading_end_points: int = 3
    """Points an end third of the box needs for its top height to count."""
    heading_column: float = 0.5
    """Window (m, along the length) of the skyline that, with the 90th percentile of the heights,
    makes an end third's top (see ``heading.end_heights``): several scan columns even far away,
    two windows along a bonnet. 0: the percentile alone (round 1)."""
    heading_min_step: float = 0.1
    """Metres the two end thirds' tops must differ by to tell the front."""
    heading_bonnet_drop: float = 0.3
    """With one end third seen beside the middle one (the other hidden), that end is the front
    when its top lies this far (m) below the middle's: a bonnet sits 0.5-0.6 m under the roof, a
    boot lid's third reaches up the rear window. 0 turns the cue off."""
    traffic_side: str = "none"
    """``right`` or ``left``-hand traffic, or ``none``: with no profile, a vehicle beside the
    sensor's lane on the oncoming side faces the sensor (-x), any other drives its way (+x)."""
    lane_half_width: float = 1.75
    """Metres from the sensor's line to the oncoming lanes (half a 3.5 m lane)."""

    # --- growing a box where the scanner could not see (line of sight) ------------------------------
    sight_step: float = 0.2
    """Metres between line-of-sight samples when a box grows toward its class size."""
    sight_lateral: tuple[float, ...] = (0.2, 0.5, 0.8)
    """Where across the side (shares of its width) the line-of-sight test looks."""
    sight_heights: tuple[float, ...] = (0.5, 0.8)
    """Metres above the ground where the line-of-sight test looks (at most 0.6 of the object's
    height): the lower body of a car, a person's legs; beams that pass there hit the road behind,
    not the sky. Space counts as seen through only when it is at every height."""
    dark_range: float = 60.0
    """Metres: a beam that would meet the road closer than this returns something unless a dark
    surface swallowed it, so a missing return there may be the object; farther, a missing return
    is no evidence, and the box does not grow on it."""
    face_tol: float = 0.2
    """Points this close (m) to a rectangle side lie on that side."""
    face_min_points: int = 5
    """A side needs this many points to count as seen ..."""
    face_cover: float = 0.7
    """... spread over this share of the rectangle's extent along it."""
    face_probe: float = 0.15
    """Metres outside a seen side where its continuation is probed: a seen side ends where it
    ends."""
    face_max_height: float = 0.6
    """Share of the object's height below which its side panels lie: a side is seen by its panels,
    below the windows; roof and bonnet reach every side."""
    near_face_tol: float = 0.3
    """Metres from the side facing the sensor within which the low body's points show that side
    as the near face (``sight.near_face``): a box never grows toward the sensor past it."""
    shadow_free_share: float = 0.5
    """Behind a seen near face (in its shadow) the growth stops only where more than this share
    of the samples across the side see through: beams pass a rounded flank and a narrow
    fragment's edge, and through windows; elsewhere any one of them stops it."""
    end_on_length: bool = True
    """A vehicle seen end-on (its near face across one axis, no side along it, ``sight``) has its
    length along that axis, away from the sensor: the face it shows is its width."""
    end_on_max_angle: float = 30.0
    """Degrees between that axis and the line of sight at most: a face seen end-on faces the
    sensor; one the line of sight meets at a slant is part of a side."""
    shadow_side_max: float = 1.0
    """... when the object is seen end-on: no side along that axis shows over this length (m);
    a seen side's end is evidence, and there any sample seen through stops the growth."""
    near_face_min_points: int = 3
    """Low-body points that side needs ..."""
    near_face_share: float = 0.1
    """... and the share of the low body's points."""
    face_min_share: float = 0.9
    """A seen side ends the object only when it is at least this share of the class's smallest
    member: a shorter one may be a fragment, or a side seen at a grazing angle."""

    # --- image click: a pixel's ray becomes the click (see ``image_click``) ----------------------
    ray_pixels: float = 4.0
    """Pixels around the clicked one whose points count as what it shows: a click's slack in the
    image; the cone's half-angle is atan(ray_pixels / focal length)."""
    ray_half_angle_deg: float = 0.32
    """The cone's half-angle (deg) when no focal length is given: 4 px at KITTI's 721 px."""
    ray_gap: float = 0.6
    """A depth jump (m) along the ray larger than this separates two things the ray meets: the
    front of a car from the wall behind it, a person from the car they stand before."""
    ray_gap_per_metre: float = 0.01
    """... or larger than this per metre of depth, far away where scan lines lie apart."""
    ray_min_points: int = 3
    """Points the nearest depth run needs to be an object: one or two are a stray return."""
    ray_widen: int = 3
    """Times the cone doubles while it finds nothing (a pixel between scan rings, a sparse far
    object)."""

    def __post_init__(self) -> None:
        if self.mode not in ("grow", "dbscan"):
            raise InputError(f"mode must be 'grow' or 'dbscan', got {self.mode!r}")
        if self.traffic_side not in ("right", "left", "none"):
            raise InputError(f"traffic_side must be 'right', 'left' or 'none', got {self.traffic_side!r}")
        for name in ("criterion", "outline_criterion"):
            value = getattr(self, name)
            if not value or any(c not in ("closeness", "variance", "area") for c in value.split("+")):
                raise InputError(f"{name} must be closeness, variance, area or a sum of them "
                                 f"joined by '+', got {value!r}")
        # settings read back from JSON hold lists: as tuples they compare equal to the defaults
        try:
            self.sight_lateral = tuple(float(v) for v in self.sight_lateral)
            self.sight_heights = tuple(float(v) for v in self.sight_heights)
            self.vehicle_class_bias = {str(k): float(v) for k, v in dict(self.vehicle_class_bias).items()}
        except (TypeError, ValueError):
            raise InputError("sight_lateral and sight_heights must be lists of numbers, "
                             "vehicle_class_bias a mapping of class names to numbers") from None
        for name in ("radius", "max_extent", "seed_radius", "voxel", "dbscan_eps", "angle_step_deg",
                     "grow_z_scale", "split_factor"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be positive")
        if self.min_points < 1:
            raise InputError("min_points must be at least 1")
        for name in ("ring_gap_factor", "complete_factor", "complete_max_radius", "complete_top_margin",
                     "complete_min_share", "sheet_rough_tol", "sheet_tall_above"):
            if not getattr(self, name) >= 0:  # NaN fails too
                raise InputError(f"{name} must be zero or more")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> OneClickParams:
        """Build from user settings; unknown keys are refused, so a typo is not silently ignored."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"unknown one-click parameters: {unknown}")
        defaults = cls()
        for name, value in data.items():
            default = getattr(defaults, name)
            if isinstance(default, bool):
                ok = isinstance(value, bool)
            elif isinstance(default, (int, float)):
                ok = (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                      and (isinstance(default, float) or isinstance(value, int)))
            elif isinstance(default, str):
                ok = isinstance(value, str)
            elif isinstance(default, dict):
                ok = isinstance(value, dict)
            else:
                ok = isinstance(value, (list, tuple))
            if not ok:
                raise InputError(f"one-click parameter {name} must be {type(default).__name__} like its "
                                 f"default {default!r}, got {value!r}")
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            raise InputError(f"bad one-click parameters: {exc}") from None


@dataclass(frozen=True)
class SizePrior:
    """Typical size of a class (m), the smallest box it gets and the largest object it can be.

    A partly seen object grows toward (length, width) where the scanner could not see; a box still
    below (min_length, min_width) then grows evenly on both sides, because reference boxes of
    people and bicycles are looser than the surface a scanner sees of them.
    """

    length: float
    width: float
    height: float
    max_length: float
    max_width: float
    min_length: float = 0.0
    min_width: float = 0.0
    length_std: float = 0.25  # relative (log) spread of the size within the class
    width_std: float = 0.12
    height_std: float = 0.12


# Means close to KITTI's training statistics; the maxima bound what one object can be, the minima
# are the smallest usual members of the class (a city car, a child).
SIZE_PRIORS: dict[str, SizePrior] = {
    "Car": SizePrior(3.9, 1.62, 1.53, 5.6, 2.1, 3.2, 1.45, 0.15, 0.15, 0.10),
    "Van": SizePrior(5.1, 1.90, 2.2, 6.6, 2.4, 4.2, 1.7, 0.12, 0.15, 0.14),
    "Truck": SizePrior(10.1, 2.6, 3.3, 17.0, 3.2, 5.5, 2.1, 0.35, 0.10, 0.14),
    "Pedestrian": SizePrior(0.84, 0.66, 1.76, 1.3, 1.1, 0.84, 0.66, 0.25, 0.2, 0.1),
    "Cyclist": SizePrior(1.76, 0.60, 1.74, 2.3, 1.1, 1.6, 0.6, 0.15, 0.2, 0.1),
}

# Classes whose outline is no rectangle (a bicycle seen from the side is a thin line with a rider
# on it): their heading is the points' principal axis, not an L-shape fit.
PRINCIPAL_AXIS_CLASSES = ("Cyclist",)
