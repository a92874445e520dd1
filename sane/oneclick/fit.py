"""From a cluster of points to a 3D box: footprint, heading, class and height.

The footprint comes from the L-shape fit, its heading scored on the object's outline (the first
return per azimuth in the band of its side panels) and a vehicle's bounds taken below its mirrors.
A partly seen box then grows toward its class's size where the scanner could not see (``sight``).
The heading (which rectangle axis is the length), and for a vehicle of unknown kind whether it is
a Car, a Van or a Truck, is the choice whose grown size (and top) is closest to the class's
typical one, which fixes end-on cars whose visible width looks like a length. The height runs from
the ground model under the box to the cluster's top, never from the lowest point seen (a bumper,
a wheel arch). The rectangle gives the heading's line; which end is the front comes last
(``heading``). A pedestrian's box is centred on the mean of its points, not on its grown outline.
Every tuning value is a field of ``OneClickParams``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import bev_corners, wrap_yaw
from sane.errors import InputError
from sane.ground import GroundModel
from sane.oneclick.context import RangeImage
from sane.oneclick.heading import orient_box
from sane.oneclick.lshape import (
    RectFit,
    fit_rectangle,
    principal_angle,
    rectangle_at,
)
from sane.oneclick.params import PRINCIPAL_AXIS_CLASSES, SIZE_PRIORS, OneClickParams, SizePrior
from sane.oneclick.sight import Allowance, floor_to_min, grow_to_prior
from sane.planes import plane_height_at
from sane.scene import PEDESTRIAN_CLASSES, VEHICLE_CLASSES


@dataclass
class BoxFit:
    box: np.ndarray  # (7,)
    class_name: str | None
    diagnostics: dict = field(default_factory=dict)
    reach: tuple | None = None  # (theta, lo (2,), hi (2,)): where the object's unseen part may be
    top_above_ground: float = 0.0


def guess_class(extent, top: float, top_span: float, params: OneClickParams | None = None) -> str:
    """A KITTI class from a cluster's size when no segmenter tells it.

    ``extent``: the fitted rectangle's two sides; ``top``: cluster top above the ground;
    ``top_span``: length of the cluster's top band (heads are narrow, roofs are not).
    """
    prm = params or OneClickParams()
    big, small = float(max(extent)), float(min(extent))
    person_like = top_span < prm.person_top_span and 0.9 <= top <= 2.3
    if person_like and big <= 1.2:
        return "Pedestrian"
    if person_like and big <= 2.4 and small <= 1.2:
        return "Cyclist"
    # vans stay under 2.6 m, trucks 2.7-4 m; a long cluster no taller than a car is cars in a row
    if top > 2.6 or (big > 7.0 and top > prm.truck_min_top):
        return "Truck"
    if big > 5.6 and top <= prm.truck_min_top:
        return "Car"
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
    yaw = float(np.mod(yaw + np.pi / 2.0, np.pi) - np.pi / 2.0)  # the line only: orient_box picks the front
    h = max(top - bottom, 0.0)
    return np.array([centre[0], centre[1], (top + bottom) / 2.0, length, width, h, wrap_yaw(yaw)])


def _below_top_gap(hag: np.ndarray, range_m: float, params: OneClickParams) -> np.ndarray:
    """Mask of the points below the first empty height band above the body: a branch or a sign
    the cluster touched must not set the object's top (nor its class)."""
    gap = max(params.top_gap, params.top_gap_per_metre * range_m)
    order = np.sort(hag)
    jumps = np.flatnonzero(np.diff(order) > gap)
    low = order[0]
    for j in jumps:  # the first gap above the lowest third of the body ends it
        if order[j] - low > 0.3 * (order[-1] - low) and order[j] - low > 0.8:
            return hag <= order[j]
    return np.ones(hag.shape, dtype=bool)


def outline_mask(xyz: np.ndarray, ground: GroundModel, params: OneClickParams | None = None) -> np.ndarray | None:
    """Mask of the object's outline: in the band of its side panels (below the windows and the
    mirrors), the point the scanner met first along each azimuth. Roof and bonnet points lie
    inside the footprint and scan rings cross them at a slant: scoring them pulls the heading of
    a dense near car by several degrees. None when the band holds too few points."""
    prm = params or OneClickParams()
    hag = ground.height_above(xyz)
    band = np.flatnonzero(hag <= prm.outline_band * hag.max())
    if band.size < 3:
        return None
    p = xyz[band]
    az = np.arctan2(p[:, 1], p[:, 0])
    r = np.hypot(p[:, 0], p[:, 1])
    b = np.floor(az / np.deg2rad(prm.outline_az_deg)).astype(np.int64)
    o = np.lexsort((r, b))
    first = np.r_[True, b[o][1:] != b[o][:-1]]
    mask = np.zeros(xyz.shape[0], dtype=bool)
    mask[band[o[first]]] = True
    return mask


def body_bounds(body: np.ndarray, ground: GroundModel, theta: float, score: float,
                top: float, params: OneClickParams | None = None) -> RectFit:
    """Rectangle of a vehicle's footprint from its body below the mirrors: KITTI boxes (and any
    sensible box) leave the side mirrors out, which stick out 0.15-0.25 m on each side at about
    two thirds of the car's height. An axis keeps the bounds of every point when the low band
    does not show most of the extent (a sparse far car whose low rings were missed)."""
    prm = params or OneClickParams()
    full = rectangle_at(body[:, :2], theta, score)
    low = body[ground.height_above(body) <= prm.mirror_band * top]
    if low.shape[0] < prm.mirror_min_points:
        return full
    band = rectangle_at(low[:, :2], theta, score)
    ok = band.extent >= prm.mirror_keep * full.extent
    lo = np.where(ok, band.lo, full.lo)
    hi = np.where(ok, band.hi, full.hi)
    return RectFit(full.theta, lo, hi, score)


def thin_bev(xyz: np.ndarray, n: int, cell: float) -> np.ndarray:
    """At most about ``n`` points spread evenly in bird's-eye view: one per grid cell, the cell
    doubling from ``cell`` (``OneClickParams.fit_thin_cell``) until few enough remain.
    Deterministic, and the outline survives (a random subset keeps the near face's density and
    jitters the heading search)."""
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
    user_size = prior is not None  # a user's box (re-fit): its size and place are the evidence
    hag = ground.height_above(xyz)
    body = xyz[hag >= params.min_height_above_ground]
    if body.shape[0] < 3:
        body = xyz
    sample = thin_bev(body, params.fit_max_points, params.fit_thin_cell)[:, :2]
    outline = outline_mask(body, ground, params)
    if outline is not None and np.count_nonzero(outline) >= params.outline_min_points:
        edge = thin_bev(body[outline], params.fit_max_points, params.fit_thin_cell)[:, :2]
        both = np.vstack([sample, edge])
        mask = np.r_[np.zeros(sample.shape[0], bool), np.ones(edge.shape[0], bool)]
        rect = fit_rectangle(both, params.outline_criterion, params.angle_step_deg, edge_mask=mask)
    else:
        rect = fit_rectangle(sample, params.criterion, params.angle_step_deg)
    keep = _below_top_gap(hag, float(np.hypot(*xyz[:, :2].mean(axis=0))), params)
    rect = rectangle_at(body[:, :2], rect.theta, rect.score)  # bounds from every point
    top_z = float(xyz[keep, 2].max())
    obj_height = max(float(hag[keep].max()), 0.3)
    major = int(np.argmax(rect.extent))
    span = top_band_span(xyz, hag, rect.axes[major])
    vehicle_said = class_name == "vehicle"  # a segmenter's class: which vehicle is left to size
    guessed = class_name is None or vehicle_said
    if guessed:
        class_name = guess_class(rect.extent, obj_height, span, params)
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
        rect = body_bounds(body, ground, rect.theta, rect.score, obj_height, params)
    if class_name in PRINCIPAL_AXIS_CLASSES and body.shape[0] >= 3:
        rect = rectangle_at(body[:, :2], principal_angle(body[:, :2]))
    diag = {"theta": rect.theta, "observed_extent": rect.extent.tolist(), "top_above_ground": obj_height,
            "top_span": span, "class_guessed": guessed}

    if candidates:
        best = None
        max_need = max(max(pr.length, pr.width) for _, pr in candidates) - float(rect.extent.min())
        # a side is seen by its panels, below the windows; roof and bonnet reach every side
        panels = body[ground.height_above(body) <= params.face_max_height * obj_height, :2]
        solid = all(c in VEHICLE_CLASSES for c, _ in candidates) and not user_size
        allowance = Allowance(rect, ground, visibility, obj_height, max(max_need, 0.0), panels, params, solid)
        bias = params.vehicle_class_bias
        axes = (0, 1)
        # seen end-on: only the near face across an axis that runs along the line of sight, no
        # side along it. The face is the vehicle's width, so its length runs along that axis, away
        # from the sensor, whatever the space behind the face allowed (far off, no return is no
        # evidence either way). A face the line of sight meets at a slant is a side seen in part.
        sight = ((rect.lo + rect.hi) / 2.0) @ rect.axes
        sight = sight / max(float(np.linalg.norm(sight)), 1e-6)
        end_on = [k for k in (0, 1) if allowance.end_on[k]
                  and abs(float(rect.axes[k] @ sight)) >= np.cos(np.deg2rad(params.end_on_max_angle))] \
            if solid and yaw_hint is None else []
        if params.end_on_length and len(end_on) == 1:
            k = end_on[0]
            if float(rect.extent[1 - k]) <= max(pr.max_width for _, pr in candidates):
                axes = (k,)
                diag["end_on"] = True
        for cls, pr in candidates:
            h_cost = _height_cost(obj_height, pr) + bias.get(cls, 0.0) if len(candidates) > 1 else 0.0
            for length_axis in axes:
                lo, hi, grown, r_lo, r_hi = grow_to_prior(rect, length_axis, pr, allowance)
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
        lo, hi = floor_to_min(lo, hi, length_axis, prior, allowance.near)
        diag["grown"] = [float(g) for g in grown]
    else:
        if yaw_hint is not None:
            length_axis = int(abs(np.sin(rect.theta - yaw_hint)) > abs(np.cos(rect.theta - yaw_hint)))
        else:
            length_axis = major
        lo, hi = rect.lo, rect.hi
        reach = (rect.theta, lo, hi)
    box = rect_to_box(lo, hi, rect.theta, length_axis, 0.0, 1.0)
    if class_name in PEDESTRIAN_CLASSES and params.person_centre_from_mean and not user_size:
        # a person's scan is the near half of a round body: the box centre lies just behind the
        # mean of the points (not where a rectangle grown from the seen outline puts it)
        mean_xy = body[:, :2].mean(axis=0)
        sight = mean_xy / max(float(np.linalg.norm(mean_xy)), 1e-6)
        box[:2] = mean_xy + params.person_centre_behind * sight
    bottom = ground_under(box, ground)
    top = max(top_z, bottom + 0.1)
    box[2], box[5] = (top + bottom) / 2.0, top - bottom
    box, diag["heading_cue"] = orient_box(box, xyz[keep], hag[keep], class_name, params, yaw_hint)
    diag["length_axis"] = length_axis
    return BoxFit(box, class_name, diag, reach=reach, top_above_ground=obj_height)

