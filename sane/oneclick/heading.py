"""Which end of a fitted box is the front: the 180-degree choice the rectangle fit cannot make.

The L-shape fit gives the heading's line, not its direction. A single frame still shows which end
is the front of most vehicles: a car, a van or a truck is lower at its front (bonnet, cab) than at
its rear (boot lid under the roof line, cargo box), so of the two end thirds of the box, the
lower one (the top of its points, 90th percentile) is the front. That needs both ends seen; a car
seen end-on shows one face only. Then a prior decides: by default the box faces the sensor's +x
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


def end_heights(xyz: np.ndarray, hag: np.ndarray, box: np.ndarray, min_points: int) -> np.ndarray:
    """(rear, middle, front) top heights above ground: the 90th percentile of the points' heights in
    each third of the box's length, front = +yaw end; NaN for a third with too few points."""
    axis = np.array([np.cos(box[6]), np.sin(box[6])])
    x = (np.asarray(xyz, dtype=np.float64)[:, :2] - box[:2]) @ axis / max(float(box[3]), 1e-6)
    third = np.digitize(x, [-1.0 / 6.0, 1.0 / 6.0])  # 0 rear, 1 middle, 2 front
    out = np.full(3, np.nan)
    for k in range(3):
        h = hag[third == k]
        if h.size >= min_points:
            out[k] = float(np.percentile(h, 90))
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
        rear, _, front = end_heights(xyz, hag, out, params.heading_end_points)
        if np.isfinite(rear) and np.isfinite(front) and abs(rear - front) >= params.heading_min_step:
            vote, cue = (1.0 if front < rear else -1.0), "profile"
    if vote < 0:
        out[6] = wrap_yaw(out[6] + np.pi)
    return out, cue
