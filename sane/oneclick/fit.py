"""From a cluster of points to a 3D box: footprint, heading, class size prior, height.

The footprint comes from the L-shape fit, its heading scored on the object's outline (the
first return per azimuth in the band of its side panels) and a vehicle's bounds taken below its
mirrors. A scanner sees one or two sides of an object, so the
fitted rectangle is often too short or too narrow. Each side the rectangle has to grow to reach the
class's typical size is checked along the scanner's lines of sight: the box may grow into space
the scanner could not see (behind the object itself, or behind something nearer), and stops where
the beams went through (a fully seen short car is not stretched). The far side grows first, so the
seen side stays where it was observed. The heading (which rectangle axis is the length), and for a
vehicle of unknown kind whether it is a Car, a Van or a Truck, is the choice whose grown size (and
top) is closest to the class's typical one, which fixes end-on cars whose visible width looks like
a length. The height runs from the ground model under the box to the cluster's top, never from the
lowest point seen (a bumper, a wheel arch).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sane.boxes import as_boxes, bev_corners, to_box_frame, wrap_yaw
from sane.errors import InputError
from sane.ground import GroundModel, fit_plane_ransac, plane_height_at
from sane.oneclick.context import FREE, UNKNOWN, RangeImage
from sane.oneclick.lshape import (
    RectFit,
    fit_rectangle,
    principal_angle,
    rectangle_at,
)
from sane.oneclick.params import SIZE_PRIORS, OneClickParams, SizePrior
from sane.scene import VEHICLE_CLASSES

SUBSAMPLE_CELL = 0.05  # metres: the finest bird's-eye grid the heading search thins points on
EXTENSION_STEP = 0.2  # metres between line-of-sight samples when a box grows
LATERAL_SAMPLES = (0.2, 0.5, 0.8)  # where across the side the line-of-sight test looks
FACE_TOL = 0.2  # metres: points this close to a rectangle side lie on that side
FACE_MIN_POINTS = 5  # a side needs this many points to count as seen
FACE_COVER = 0.7  # ... spread over this share of the rectangle's extent along it
FACE_PROBE = 0.15  # metres outside a seen side where its continuation is probed
FACE_MAX_HEIGHT = 0.6  # share of the object's height below which its side panels lie
FACE_MIN_SHARE = 0.9  # a seen side ends the object when at least this share of the class minimum
DARK_RANGE = 60.0  # metres: a beam that would meet the road closer than this returns something
# unless a dark surface swallowed it
PERSON_TOP_SPAN = 0.7  # metres: the top quarter of a person (head, shoulders) is narrower
# a small preference for the common vehicle when two explain the points equally well
CLASS_BIAS = {"Car": 0.0, "Van": 1.0, "Truck": 2.0}
# classes whose outline is no rectangle: their heading is the points' principal axis
PRINCIPAL_AXIS_CLASSES = ("Cyclist",)
TOP_GAP = 0.3  # metres: an empty height band this tall separates the body from what is above
TOP_GAP_PER_METRE = 0.0105  # ... wider far away, where scan lines lie 0.007 m per metre apart
OUTLINE_BAND = 0.6  # share of the object's height below which its outline is taken (panels)
OUTLINE_AZ_DEG = 0.4  # azimuth bin (deg) of the outline: a few of the scanner's columns
OUTLINE_MIN_POINTS = 15  # fewer outline points: the heading comes from all points (sparse far car)
OUTLINE_CRITERION = "variance"  # thin edges: the outline is one scan surface, not a cloud
MIRROR_BAND = 0.6  # share of a vehicle's height below which its footprint is taken (no mirrors)
MIRROR_MIN = 20  # points that band needs to set the footprint
MIRROR_KEEP = 0.7  # ... and the share of each axis's full extent it must show
SIGHT_HEIGHTS = (0.5, 0.8)  # metres above the ground where the line-of-sight test looks: the
# lower body of a car, a person's legs; beams that pass there hit the road behind, not the sky


@dataclass
class BoxFit:
    box: np.ndarray  # (7,)
    class_name: str | None
    diagnostics: dict = field(default_factory=dict)
    reach: tuple | None = None  # (theta, lo (2,), hi (2,)): where the object's unseen part may be
    top_above_ground: float = 0.0


def guess_class(extent, top: float, top_span: float) -> str:
    """A KITTI class from a cluster's size when no segmenter tells it.

    ``extent``: the fitted rectangle's two sides; ``top``: cluster top above the ground;
    ``top_span``: length of the cluster's top band (heads are narrow, roofs are not).
    """
    big, small = float(max(extent)), float(min(extent))
    person_like = top_span < PERSON_TOP_SPAN and 0.9 <= top <= 2.3
    if person_like and big <= 1.2:
        return "Pedestrian"
    if person_like and big <= 2.4 and small <= 1.2:
        return "Cyclist"
    if top > 2.6 or big > 7.0:  # vans stay under 2.6 m, trucks 2.7-4 m
        return "Truck"
    if top > 1.9 or big > 5.6:  # cars stand 1.4-1.7 m, vans 1.9-2.5 m
        return "Van"
    return "Car"


def top_band_span(xyz: np.ndarray, hag: np.ndarray, axis_xy: np.ndarray) -> float:
    """Spread (m) along ``axis_xy`` of the points in the top quarter of the cluster's height."""
    top = float(hag.max()) if hag.size else 0.0
    band = xyz[hag >= 0.75 * top, :2] @ axis_xy
    if band.size < 2:
        return 0.0
    lo, hi = np.percentile(band, [5, 95])
    return float(hi - lo)


def _seen_face(rect: RectFit, k: int, xy: np.ndarray):
    """(lateral position, seen length) of the side parallel to axis ``k`` that faces the sensor,
    when the points show that side along most of the rectangle (then the object's extent along
    ``k`` is where that side ends); None when that side was not seen."""
    m = 1 - k
    proj = xy @ rect.axes.T  # (n, 2) in the rectangle's axes; the sensor (origin) projects to 0
    near_edge = rect.lo[m] if 0.0 < (rect.lo[m] + rect.hi[m]) / 2.0 else rect.hi[m]
    on = np.abs(proj[:, m] - near_edge) <= FACE_TOL
    extent = rect.hi[k] - rect.lo[k]
    if on.sum() < FACE_MIN_POINTS or extent <= 0:
        return None
    along = np.sort(proj[on, k])
    covered = along[-1] - along[0]
    biggest_gap = float(np.diff(along).max()) if along.size > 1 else extent
    if covered >= FACE_COVER * extent and biggest_gap <= 0.5 * extent:
        return float(near_edge), float(covered)
    return None


def _side_allowance(rect: RectFit, k: int, sign: int, need: float, ground: GroundModel,
                    visibility: RangeImage | None, heights: tuple[float, float],
                    face: float | None = None) -> float:
    """How far (m, <= need) side ``sign`` of axis ``k`` may move out before the scanner saw
    through the space it would take. ``face``: the lateral position of a seen side along ``k``,
    whose continuation (just outside it) is then probed too: a seen side ends where it ends."""
    if need <= 0:
        return 0.0
    if visibility is None:
        return need
    axes = rect.axes
    m = 1 - k
    steps = np.arange(1, int(np.ceil(need / EXTENSION_STEP)) + 1) * EXTENSION_STEP
    steps = np.minimum(steps, need)
    edge = rect.hi[k] if sign > 0 else rect.lo[k]
    along = edge + sign * steps  # (S,)
    lateral = rect.lo[m] + np.array(LATERAL_SAMPLES) * (rect.hi[m] - rect.lo[m])
    if face is not None:
        outward = -1.0 if face <= (rect.lo[m] + rect.hi[m]) / 2.0 else 1.0
        lateral = np.append(lateral, face + outward * FACE_PROBE)
    coord = np.zeros((steps.size, lateral.size, 2))
    coord[..., k] = along[:, None]
    coord[..., m] = lateral[None, :]
    xy = coord.reshape(-1, 2) @ axes  # back to x, y
    g = ground.height_at(xy)
    rng = np.hypot(xy[:, 0], xy[:, 1])
    free = np.ones(xy.shape[0], dtype=bool)
    for h in heights:  # seen through at both heights: nothing there (one alone may be a gap
        # under a sill or between legs)
        state = visibility.visibility(np.column_stack([xy, g + h]))
        # no return at all: near by, a dark (absorbing) surface, so possibly our object; but a
        # beam that would only meet the road far away returns nothing anyway: no evidence there,
        # and the box must not grow on no evidence
        drop = np.maximum(-g - h, 1e-3)  # the beam's height above the road at the sample
        road_hit = rng * np.maximum(-g, 1e-3) / drop
        free &= (state == FREE) | ((state == UNKNOWN) & (road_hit > DARK_RANGE))
    blocked = free.reshape(steps.size, lateral.size).any(axis=1)  # a beam went through: nothing there
    if not blocked.any():
        return need
    first = int(np.argmax(blocked))
    return float(steps[first - 1]) if first > 0 else 0.0


class _Allowance:
    """``_side_allowance`` of one rectangle, computed once per side for the largest growth any
    candidate class asks (a shorter growth is allowed up to the same first blocked step)."""

    def __init__(self, rect: RectFit, ground: GroundModel, visibility: RangeImage | None,
                 obj_height: float, max_need: float, xy: np.ndarray):
        self.rect, self.ground, self.visibility = rect, ground, visibility
        self.heights = tuple(min(h, 0.6 * obj_height) for h in SIGHT_HEIGHTS)
        self.max_need = max_need
        self.faces = [_seen_face(rect, k, xy) for k in (0, 1)]
        self.cache: dict = {}

    def __call__(self, k: int, sign: int, need: float, floor: float) -> float:
        # a seen side ends the object only when it is as long as the class's smallest member:
        # a shorter one may be a fragment, or a side seen at a grazing angle
        face = self.faces[k]
        face = face[0] if face is not None and face[1] >= FACE_MIN_SHARE * floor else None
        key = (k, sign, face is not None)
        if key not in self.cache:
            self.cache[key] = _side_allowance(self.rect, k, sign, self.max_need, self.ground,
                                              self.visibility, self.heights, face)
        return min(need, self.cache[key])


def _grow_to_prior(rect: RectFit, length_axis: int, prior: SizePrior, allowance: _Allowance):
    """Rectangle bounds after growing toward the prior, far side first.

    Returns (lo, hi, grown per axis, reach_lo, reach_hi): ``reach`` is how far each side could
    go on its own, the space the object may hide in (where its unseen pieces would lie)."""
    lo, hi = rect.lo.copy(), rect.hi.copy()
    reach_lo, reach_hi = rect.lo.copy(), rect.hi.copy()
    axes = rect.axes
    grown = [0.0, 0.0]
    for k in (0, 1):
        target = prior.length if k == length_axis else prior.width
        floor = prior.min_length if k == length_axis else prior.min_width
        need = target - (hi[k] - lo[k])
        if need <= 0:
            continue
        allow = {sign: allowance(k, sign, need, floor) for sign in (1, -1)}
        reach_hi[k] += allow[1]
        reach_lo[k] -= allow[-1]
        # which end lies farther from the sensor: grow that one first
        mid_other = (lo[1 - k] + hi[1 - k]) / 2.0
        ends = {}
        for sign in (1, -1):
            p = np.zeros(2)
            p[k] = hi[k] if sign > 0 else lo[k]
            p[1 - k] = mid_other
            ends[sign] = float(np.linalg.norm(p @ axes))
        far = 1 if ends[1] >= ends[-1] else -1
        for sign in (far, -far):
            step = min(need, allow[sign])
            if sign > 0:
                hi[k] += step
            else:
                lo[k] -= step
            need -= step
            grown[k] += step
    return lo, hi, grown, reach_lo, reach_hi


def _floor_to_min(lo, hi, length_axis: int, prior: SizePrior):
    """Grow evenly on both sides what is still below the class's smallest size."""
    lo, hi = lo.copy(), hi.copy()
    for k in (0, 1):
        floor = prior.min_length if k == length_axis else prior.min_width
        short = floor - (hi[k] - lo[k])
        if short > 0:
            lo[k] -= short / 2.0
            hi[k] += short / 2.0
    return lo, hi


def _size_cost(length: float, width: float, prior: SizePrior) -> float:
    """Squared log-size deviations from the prior, in units of the class's spread."""
    return ((np.log(max(length, 1e-3) / prior.length) / prior.length_std) ** 2
            + (np.log(max(width, 1e-3) / prior.width) / prior.width_std) ** 2)


def _height_cost(top: float, prior: SizePrior) -> float:
    """Like ``_size_cost`` for the cluster's top; a top below the prior costs a third as much,
    since sparse scan lines often miss an object's top (never make it taller)."""
    dev = np.log(max(top, 0.1) / prior.height) / prior.height_std
    return float(dev**2 if dev > 0 else (dev / 3.0) ** 2)


def rect_to_box(rect_lo, rect_hi, theta: float, length_axis: int, bottom: float, top: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    axes = np.array([[c, s], [-s, c]])
    centre = ((np.asarray(rect_lo) + np.asarray(rect_hi)) / 2.0) @ axes
    ext = np.asarray(rect_hi) - np.asarray(rect_lo)
    length, width = (ext[0], ext[1]) if length_axis == 0 else (ext[1], ext[0])
    yaw = theta if length_axis == 0 else theta + np.pi / 2.0
    yaw = float(np.mod(yaw + np.pi / 2.0, np.pi) - np.pi / 2.0)  # heading sign is not observable
    h = max(top - bottom, 0.0)
    return np.array([centre[0], centre[1], (top + bottom) / 2.0, length, width, h, wrap_yaw(yaw)])


def _below_top_gap(hag: np.ndarray, range_m: float) -> np.ndarray:
    """Mask of the points below the first empty height band above the body: a branch or a sign
    the cluster touched must not set the object's top (nor its class)."""
    gap = max(TOP_GAP, TOP_GAP_PER_METRE * range_m)
    order = np.sort(hag)
    jumps = np.flatnonzero(np.diff(order) > gap)
    low = order[0]
    for j in jumps:  # the first gap above the lowest third of the body ends it
        if order[j] - low > 0.3 * (order[-1] - low) and order[j] - low > 0.8:
            return hag <= order[j]
    return np.ones(hag.shape, dtype=bool)


def outline_mask(xyz: np.ndarray, ground: GroundModel) -> np.ndarray | None:
    """Mask of the object's outline: in the band of its side panels (below the windows and the
    mirrors), the point the scanner met first along each azimuth. Roof and bonnet points lie
    inside the footprint and scan rings cross them at a slant: scoring them pulls the heading of
    a dense near car by several degrees. None when the band holds too few points."""
    hag = ground.height_above(xyz)
    band = np.flatnonzero(hag <= OUTLINE_BAND * hag.max())
    if band.size < 3:
        return None
    p = xyz[band]
    az = np.arctan2(p[:, 1], p[:, 0])
    r = np.hypot(p[:, 0], p[:, 1])
    b = np.floor(az / np.deg2rad(OUTLINE_AZ_DEG)).astype(np.int64)
    o = np.lexsort((r, b))
    first = np.r_[True, b[o][1:] != b[o][:-1]]
    mask = np.zeros(xyz.shape[0], dtype=bool)
    mask[band[o[first]]] = True
    return mask


def body_bounds(body: np.ndarray, ground: GroundModel, theta: float, score: float,
                top: float) -> RectFit:
    """Rectangle of a vehicle's footprint from its body below the mirrors: KITTI boxes (and any
    sensible box) leave the side mirrors out, which stick out 0.15-0.25 m on each side at about
    two thirds of the car's height. An axis keeps the bounds of every point when the low band
    does not show most of the extent (a sparse far car whose low rings were missed)."""
    full = rectangle_at(body[:, :2], theta, score)
    low = body[ground.height_above(body) <= MIRROR_BAND * top]
    if low.shape[0] < MIRROR_MIN:
        return full
    band = rectangle_at(low[:, :2], theta, score)
    ok = band.extent >= MIRROR_KEEP * full.extent
    lo = np.where(ok, band.lo, full.lo)
    hi = np.where(ok, band.hi, full.hi)
    return RectFit(full.theta, lo, hi, score)


def thin_bev(xyz: np.ndarray, n: int) -> np.ndarray:
    """At most about ``n`` points spread evenly in bird's-eye view: one per grid cell, the cell
    doubling from 5 cm until few enough remain. Deterministic, and the outline survives (a random
    subset keeps the near face's density and jitters the heading search)."""
    cell = SUBSAMPLE_CELL
    while xyz.shape[0] > n:
        keys = np.floor(xyz[:, :2] / cell).astype(np.int64)
        _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
        if first.size <= n:
            return xyz[np.sort(first)]
        cell *= 2.0
    return xyz


def ground_under(box: np.ndarray, ground) -> float:
    """Ground height under a box: median over its centre and four corners."""
    xy = np.vstack([box[None, :2], bev_corners(box)[0]])
    if isinstance(ground, GroundModel):
        return float(np.median(ground.height_at(xy)))
    if ground is None:
        raise InputError("no ground given")
    what = "ground must be a GroundModel, a plane (a, b, c, d) or a height"
    try:
        g = np.asarray(ground, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what}, got {ground!r}") from None
    if g.size == 1:
        return float(g.reshape(()))
    if g.shape == (4,):
        return float(np.median(plane_height_at(g, xy)))
    raise InputError(f"{what}, got shape {g.shape}")


def fit_cluster(xyz: np.ndarray, ground: GroundModel, params: OneClickParams,
                class_name: str | None = None, visibility: RangeImage | None = None,
                prior: SizePrior | None = None, yaw_hint: float | None = None) -> BoxFit:
    """Fit a box to one object's points (n, 3) standing on ``ground``."""
    xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
    hag = ground.height_above(xyz)
    body = xyz[hag >= params.min_height_above_ground]
    if body.shape[0] < 3:
        body = xyz
    sample = thin_bev(body, params.fit_max_points)[:, :2]
    outline = outline_mask(body, ground)
    if outline is not None and np.count_nonzero(outline) >= OUTLINE_MIN_POINTS:
        edge = thin_bev(body[outline], params.fit_max_points)[:, :2]
        both = np.vstack([sample, edge])
        mask = np.r_[np.zeros(sample.shape[0], bool), np.ones(edge.shape[0], bool)]
        rect = fit_rectangle(both, OUTLINE_CRITERION, params.angle_step_deg, edge_mask=mask)
    else:
        rect = fit_rectangle(sample, params.criterion, params.angle_step_deg)
    keep = _below_top_gap(hag, float(np.hypot(*xyz[:, :2].mean(axis=0))))
    rect = rectangle_at(body[:, :2], rect.theta, rect.score)  # bounds from every point
    top_z = float(xyz[keep, 2].max())
    obj_height = max(float(hag[keep].max()), 0.3)
    major = int(np.argmax(rect.extent))
    span = top_band_span(xyz, hag, rect.axes[major])
    vehicle_said = class_name == "vehicle"  # a segmenter's class: which vehicle is left to size
    guessed = class_name is None or vehicle_said
    if guessed:
        class_name = guess_class(rect.extent, obj_height, span)
        if vehicle_said and class_name not in VEHICLE_CLASSES:
            class_name = "Car"
    if prior is not None:
        candidates = [(class_name, prior)]
    elif not params.use_size_priors:
        candidates = []
    elif guessed and class_name in VEHICLE_CLASSES:
        # which vehicle: the one whose size and height explain what was seen best
        candidates = [(c, SIZE_PRIORS[c]) for c in ("Car", "Van", "Truck")]
    else:
        candidates = [(class_name, SIZE_PRIORS[class_name])] if class_name in SIZE_PRIORS else []
    if class_name in VEHICLE_CLASSES:
        rect = body_bounds(body, ground, rect.theta, rect.score, obj_height)
    if class_name in PRINCIPAL_AXIS_CLASSES and body.shape[0] >= 3:
        rect = rectangle_at(body[:, :2], principal_angle(body[:, :2]))
    diag = {"theta": rect.theta, "observed_extent": rect.extent.tolist(), "top_above_ground": obj_height,
            "top_span": span, "class_guessed": guessed}

    if candidates:
        best = None
        max_need = max(max(pr.length, pr.width) for _, pr in candidates) - float(rect.extent.min())
        # a side is seen by its panels, below the windows; roof and bonnet reach every side
        panels = body[ground.height_above(body) <= FACE_MAX_HEIGHT * obj_height, :2]
        allowance = _Allowance(rect, ground, visibility, obj_height, max(max_need, 0.0), panels)
        for cls, pr in candidates:
            h_cost = _height_cost(obj_height, pr) + CLASS_BIAS.get(cls, 0.0) if len(candidates) > 1 else 0.0
            for length_axis in (0, 1):
                lo, hi, grown, r_lo, r_hi = _grow_to_prior(rect, length_axis, pr, allowance)
                ext = hi - lo
                length, width = (ext[0], ext[1]) if length_axis == 0 else (ext[1], ext[0])
                cost = _size_cost(length, width, pr) + h_cost
                if yaw_hint is not None:
                    yaw = rect.theta + (np.pi / 2.0 if length_axis else 0.0)
                    cost += 100.0 * abs(np.sin(yaw - yaw_hint))  # the user's heading wins
                if best is None or cost < best[0]:
                    best = (cost, cls, pr, length_axis, lo, hi, grown, r_lo, r_hi)
        _, class_name, prior, length_axis, lo, hi, grown, r_lo, r_hi = best
        reach = (rect.theta, r_lo, r_hi)
        # the heading was chosen on what the scanner allows; only now the floor (it would make
        # every heading look plausible)
        lo, hi = _floor_to_min(lo, hi, length_axis, prior)
        diag["grown"] = [float(g) for g in grown]
    else:
        if yaw_hint is not None:
            length_axis = int(abs(np.sin(rect.theta - yaw_hint)) > abs(np.cos(rect.theta - yaw_hint)))
        else:
            length_axis = major
        lo, hi = rect.lo, rect.hi
        reach = (rect.theta, lo, hi)
    box = rect_to_box(lo, hi, rect.theta, length_axis, 0.0, 1.0)
    bottom = ground_under(box, ground)
    top = max(top_z, bottom + 0.1)
    box[2], box[5] = (top + bottom) / 2.0, top - bottom
    diag["length_axis"] = length_axis
    return BoxFit(box, class_name, diag, reach=reach, top_above_ground=obj_height)


# --- the two public helpers of the UI ------------------------------------------------------------


def _ransac_ground_near(points: np.ndarray, box: np.ndarray):
    """Local ground plane from the lowest points around a box's footprint (no ground model)."""
    local = to_box_frame(points, box)
    ring = (np.abs(local[:, 0]) <= box[3] / 2 + 2.0) & (np.abs(local[:, 1]) <= box[4] / 2 + 2.0)
    z = points[ring, 2]
    if z.size < 3:
        return None
    low = points[ring][z <= np.percentile(z, 30)]
    plane, inliers = fit_plane_ransac(low)
    if plane is None or inliers.sum() < 3 or plane[2] < 0.9:  # a tilted "ground" is a wall
        return None
    return plane


def estimate_height(points, box, ground=None, ground_tol: float = 0.2, max_height: float = 5.0) -> np.ndarray:
    """The box with its bottom on the ground and its top at the highest point above its footprint.

    ``ground``: a GroundModel, a plane (a, b, c, d), a ground height, or None (a RANSAC plane
    through the lowest points around the box). Returns a new (7,) box; the footprint is kept.
    """
    b = as_boxes(box, name="box")[0]
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    p = p[np.all(np.isfinite(p[:, :3]), axis=1), :3]
    if ground is None:
        ground = _ransac_ground_near(p, b)
    local = to_box_frame(p, b)
    inside = (np.abs(local[:, 0]) <= b[3] / 2) & (np.abs(local[:, 1]) <= b[4] / 2)
    if ground is None:  # no plane: the lowest point of the footprint is the best we have
        if not inside.any():
            return b
        bottom = float(p[inside, 2].min())
    else:
        bottom = ground_under(b, ground)
    z = p[inside, 2]
    z = z[(z > bottom + ground_tol) & (z < bottom + max_height)]
    if z.size == 0:
        out = b.copy()
        out[2] = bottom + b[5] / 2.0
        return out
    top = float(z.max())
    out = b.copy()
    out[2], out[5] = (top + bottom) / 2.0, top - bottom
    return out


def fit_box_to_points(points, hint_box=None, ground=None, class_name: str | None = None,
                      params: OneClickParams | None = None, margin: float = 0.3,
                      visibility: RangeImage | None = None) -> np.ndarray:
    """Re-fit a box to the points it holds (the UI's "re-fit" on a box the user moved).

    With ``hint_box`` the points inside it (grown by ``margin``) are used, its heading picks which
    fitted axis is the length, and its size is the prior a partly seen object grows to. Without
    one, every given point is the object. ``ground`` as in ``estimate_height``. Returns (7,).
    """
    prm = params or OneClickParams()
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    p = p[np.all(np.isfinite(p[:, :3]), axis=1), :3]
    hint = None if hint_box is None else as_boxes(hint_box, name="hint_box")[0]
    if hint is not None:
        local = to_box_frame(p, hint)
        keep = ((np.abs(local[:, 0]) <= hint[3] / 2 + margin) & (np.abs(local[:, 1]) <= hint[4] / 2 + margin)
                & (np.abs(local[:, 2]) <= hint[5] / 2 + margin))
        region = p
        p = p[keep]
    else:
        region = p
    if ground is None:
        ref = hint if hint is not None else (np.r_[p.mean(axis=0), 1, 1, 1, 0] if p.size else None)
        plane = _ransac_ground_near(region, ref) if ref is not None else None
        if plane is not None:
            ground_model = _PlaneGround(plane)
        elif hint is not None:
            ground_model = _PlaneGround(np.array([0, 0, 1.0, -(hint[2] - hint[5] / 2)]))
        elif p.size:
            ground_model = _PlaneGround(np.array([0, 0, 1.0, -p[:, 2].min()]))
        else:
            ground_model = None
    elif isinstance(ground, GroundModel):
        ground_model = ground
    else:
        g = np.asarray(ground, dtype=np.float64)
        ground_model = _PlaneGround(g if g.shape == (4,) else np.array([0, 0, 1.0, -float(g)]))
    if ground_model is not None and p.size:
        p = p[ground_model.height_above(p) >= prm.min_height_above_ground * 0.5]
    if p.shape[0] < 3:
        if hint is None:
            raise InputError("fewer than 3 object points to fit a box to")
        return hint.copy()
    prior = None
    if hint is not None and prm.use_size_priors:
        prior = SizePrior(hint[3], hint[4], hint[5], hint[3], hint[4])
    elif class_name is None:  # no hint, no class: the points are all there is to the object
        prm = replace(prm, use_size_priors=False)
    fit = fit_cluster(p, ground_model, prm, class_name=class_name, visibility=visibility,
                      prior=prior, yaw_hint=None if hint is None else float(hint[6]))
    return fit.box


class _PlaneGround(GroundModel):
    """A plane dressed as a GroundModel, so one code path serves both."""

    def __init__(self, plane):
        self.plane = np.asarray(plane, dtype=np.float64)
        super().__init__(np.zeros(2), 1.0, np.zeros((1, 1)), np.zeros((1, 1), bool))

    def height_at(self, xy) -> np.ndarray:
        return plane_height_at(self.plane, np.asarray(xy, dtype=np.float64)[..., :2])
