"""Which end of a fitted box is the front: the 180-degree choice the rectangle fit cannot make.

The L-shape fit gives the heading's line, not its direction. A single frame still shows which end
is the front of most vehicles: a car, a van or a truck is lower at its front (bonnet, cab) than at
its rear (boot lid under the roof line, cargo box), so of the two end thirds of the box, the
lower one is the front. A third's top is the mean of two measures: the 90th percentile of its
points' heights, and its skyline (the median over places along it of the highest point near each
place); the percentile alone takes an end face seen from the sensor for a bonnet, since the face
adds many low points (bumper, boot) under a top as high as the roof. That needs both ends seen;
with one end and the middle seen, the end is the front only when it lies far below the middle
(a bonnet; ``OneClickParams.heading_bonnet_drop``). A car seen end-on shows one face only. Then
a prior decides: by default the box faces the sensor's +x
half (the way the sensor's own traffic drives); with ``OneClickParams.traffic_side`` "right" (or
"left") a vehicle beside the sensor's lane on the oncoming side faces -x instead. On the real
folders that traffic rule was right as often as wrong (multi-lane roads, cars parked either way),
so it is off by default. People and bicycles show no profile; they keep the +x prior. A user's
heading (``yaw_hint``, the UI's re-fit) always wins; in a sequence the tracker's direction of
travel is the better cue.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import wrap_yaw
from sane.oneclick.params import OneClickParams
from sane.scene import VEHICLE_CLASSES

SKYLINE_STEP = 0.1  # metres between the places along the length where the skyline is read


def end_heights(xyz: np.ndarray, hag: np.ndarray, box: np.ndarray, min_points: int,
                column: float = 0.0) -> np.ndarray:
    """(rear, middle, front) top heights above ground of each third of the box's length, front =
    the +yaw end; NaN for a third with fewer than ``min_points`` points. ``column`` 0: a third's
    top is the 90th percentile of its points' heights. ``column`` > 0: its skyline's median: at
    places every 10 cm along the length, the highest point within ``column`` / 2 of the place
    (places with no point left out); many low points of an end face seen from the sensor do not
    pull it down."""
    axis = np.array([np.cos(box[6]), np.sin(box[6])])
    along = (np.asarray(xyz, dtype=np.float64)[:, :2] - box[:2]) @ axis
    length = max(float(box[3]), 1e-6)
    third = np.digitize(along / length, [-1.0 / 6.0, 1.0 / 6.0])  # 0 rear, 1 middle, 2 front
    out = np.full(3, np.nan)
    if along.size == 0:
        return out
    if column <= 0:
        for k in range(3):
            h = np.asarray(hag, dtype=np.float64)[third == k]
            if h.size >= min_points:
                out[k] = float(np.percentile(h, 90))
        return out
    order = np.argsort(along)
    a, h = along[order], np.asarray(hag, dtype=np.float64)[order]
    half = max(column, 1e-3) / 2.0
    places = np.arange(np.floor(a[0] / SKYLINE_STEP), np.ceil(a[-1] / SKYLINE_STEP) + 1) * SKYLINE_STEP
    start = np.searchsorted(a, places - half, side="left")
    stop = np.searchsorted(a, places + half, side="right")
    filled = stop > start
    places, start, stop = places[filled], start[filled], stop[filled]
    # the highest point of each window (windows overlap: reduce over [start, stop) pairs and keep
    # every other result; a sentinel makes ``stop`` = len(h) a valid index)
    pairs = np.column_stack([start, stop]).ravel()
    tops = np.maximum.reduceat(np.r_[h, -np.inf], pairs)[::2]
    where = np.digitize(places / length, [-1.0 / 6.0, 1.0 / 6.0])
    counts = np.bincount(third, minlength=3)
    for k in range(3):
        if counts[k] >= min_points and np.any(where == k):
            out[k] = float(np.median(tops[where == k]))
    return out


def traffic_prior(box: np.ndarray, params: OneClickParams) -> float:
    """+1 when the prior says the vehicle faces the sensor's +x, -1 when it faces -x."""
    side = params.traffic_side
    if side == "none":
        return 1.0
    lateral = float(box[1]) if side == "right" else -float(box[1])
    return -1.0 if lateral > params.lane_half_width else 1.0


def orient_box(box: np.ndarray, xyz: np.ndarray, hag: np.ndarray, class_name: str | None,
               params: OneClickParams, yaw_hint: float | None = None) -> tuple[np.ndarray, str]:
    """``box`` with its yaw turned by pi where the cues say its front is the other end, and the cue
    that decided (``hint``, ``profile``, ``traffic`` or ``prior``)."""
    out = np.array(box, dtype=np.float64)
    axis = np.array([np.cos(out[6]), np.sin(out[6])])
    if yaw_hint is not None:
        if np.cos(out[6] - yaw_hint) < 0:
            out[6] = wrap_yaw(out[6] + np.pi)
        return out, "hint"
    # the sign the prior prefers, as a vote for the box's +yaw end
    if class_name in VEHICLE_CLASSES and params.heading_from_shape and params.traffic_side != "none":
        prior, cue = traffic_prior(out, params), "traffic"
    else:
        prior, cue = 1.0, "prior"
    vote = prior * (1.0 if axis[0] >= 0 else -1.0)
    if class_name in VEHICLE_CLASSES and params.heading_from_shape:
        n = params.heading_end_points
        tops = end_heights(xyz, hag, out, n)
        if params.heading_column > 0:  # the skyline too: the two tops' mean
            tops = (tops + end_heights(xyz, hag, out, n, params.heading_column)) / 2.0
        rear, mid, front = tops
        if np.isfinite(rear) and np.isfinite(front) and abs(rear - front) >= params.heading_min_step:
            vote, cue = (1.0 if front < rear else -1.0), "profile"
        elif np.isfinite(mid) and np.isfinite(rear) != np.isfinite(front) and params.heading_bonnet_drop > 0:
            # one end seen with the middle (the other hidden behind the body): a bonnet lies far
            # below the roof, a boot lid much less (the rear window slopes up over it)
            end, sign = (front, 1.0) if np.isfinite(front) else (rear, -1.0)
            if mid - end >= params.heading_bonnet_drop:
                vote, cue = sign, "bonnet"
    if vote < 0:
        out[6] = wrap_yaw(out[6] + np.pi)
    return out, cue
