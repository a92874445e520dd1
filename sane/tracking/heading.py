"""Heading re-estimation for a carried box: fit on the tracked points, constrained by the motion.

The motion model alone extrapolates the last yaw (and yaw rate), so a vehicle that starts to turn
after the last annotated frame keeps its old heading and its IoU decays step by step. Each step of
guided tracking therefore re-fits the heading on the points of the tracked box:

- the points: non-ground points inside the searched box enlarged by ``heading_margin`` (so a
  slightly rotated object is still covered);
- the fit: the L-shape "closeness" criterion (points near two perpendicular edges of their
  bounding rectangle score high), evaluated for every yaw in a window of +-``heading_max_turn``
  around the predicted yaw, all candidates at once as one (T, N) array. The window is the motion
  constraint: a rigid object cannot turn more than that in one frame, and the window (narrower
  than the criterion's pi/2 period) also settles which of the rectangle's axes is the length;
- unsure fits are refused (the prediction's yaw is kept): too few points, an object not elongated
  enough for its faces to tell a direction (pedestrians), a best yaw on the window's border (the
  true heading is not in the window, or the criterion has no peak), or a flat score.

Which end is the front: ``travel_heading`` turns a yaw by pi when the object clearly moves the
other way (speed above ``heading_min_speed`` in the world frame); for a standing object the
track's history keeps its convention (the motion model outputs the latest box's convention).
"""

from __future__ import annotations

import numpy as np

from sane.boxes import wrap_yaw
from sane.tracking.params import TrackingParams

_CLOSE_FLOOR = 0.02  # m: distances below this count as this (the criterion's d0)
_EDGE_Q = 0.01  # the rectangle's edges are the 1st and 99th percentiles of the projections


def closeness_scores(xy: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """(T,) L-shape closeness score of the points ``xy`` (N, 2) for each candidate yaw.

    For a yaw, points are projected on the two rectangle axes; each point's distance to the
    nearer of its rectangle's edges (robust extremes, ``_EDGE_Q``) is floored at ``_CLOSE_FLOOR`` and the
    score is the mean of their inverses (Zhang et al., "Efficient L-shape fitting", 2017).
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
    if xy.shape[0] == 0:
        return np.zeros(yaws.size)
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    x, y = xy[None, :, 0], xy[None, :, 1]
    a = x * c + y * s  # (T, N) along the candidate's length axis
    b = -x * s + y * c
    # the rectangle's edges at robust extremes (a stray point, a mirror, a bit of kerb would
    # otherwise set an edge: with min/max, KITTI's vans came out 0.04 rad off their labels)
    a_lo, a_hi = np.quantile(a, [_EDGE_Q, 1.0 - _EDGE_Q], axis=1)
    b_lo, b_hi = np.quantile(b, [_EDGE_Q, 1.0 - _EDGE_Q], axis=1)
    da = np.minimum(np.abs(a_hi[:, None] - a), np.abs(a - a_lo[:, None]))
    db = np.minimum(np.abs(b_hi[:, None] - b), np.abs(b - b_lo[:, None]))
    d = np.maximum(np.minimum(da, db), _CLOSE_FLOOR)
    return (1.0 / d).mean(axis=1)


def heading_points(xyz: np.ndarray, box: np.ndarray, margin: float, floor: float) -> np.ndarray:
    """(K, 2) bird's-eye points of ``xyz`` inside ``box`` enlarged by ``margin`` in l and w, above
    ``floor`` and below the box top."""
    p = np.asarray(xyz, dtype=np.float64)
    if p.shape[0] == 0:
        return np.zeros((0, 2))
    dx, dy = p[:, 0] - box[0], p[:, 1] - box[1]
    c, s = np.cos(box[6]), np.sin(box[6])
    u, v = dx * c + dy * s, -dx * s + dy * c
    top = box[2] + box[5] / 2.0
    keep = (np.abs(u) <= box[3] / 2.0 + margin) & (np.abs(v) <= box[4] / 2.0 + margin)
    keep &= (p[:, 2] >= floor) & (p[:, 2] <= top)
    return p[keep, :2]


def fit_heading(xyz: np.ndarray, box, params: TrackingParams | None = None,
                floor: float = -np.inf) -> tuple[float, bool]:
    """(yaw, sure): the heading of the object in ``box`` re-fitted on its points ``xyz``.

    The search window is ``box[6]`` +- ``params.heading_max_turn``; ``sure`` False means the fit
    was refused (see the module docstring) and ``yaw`` is then ``box[6]`` unchanged.
    """
    params = params or TrackingParams()
    box = np.asarray(box, dtype=np.float64).reshape(7)
    yaw0 = float(box[6])
    if box[3] < params.heading_min_length or box[3] < params.heading_min_elongation * max(box[4], 1e-6):
        return yaw0, False
    xy = heading_points(xyz, box, params.heading_margin, floor)
    if xy.shape[0] < params.heading_min_points:
        return yaw0, False
    if xy.shape[0] > params.heading_max_points:  # an even subsample keeps the cost bounded
        xy = xy[:: int(np.ceil(xy.shape[0] / params.heading_max_points))]
    n = max(int(round(params.heading_max_turn / params.heading_step)), 1)
    offsets = np.linspace(-params.heading_max_turn, params.heading_max_turn, 2 * n + 1)
    scores = closeness_scores(xy - box[:2], yaw0 + offsets)
    k = int(np.argmax(scores))
    if k in (0, offsets.size - 1):
        return yaw0, False  # the peak is not inside the window: not a fit we can trust
    lo, hi = float(scores.min()), float(scores[k])
    if hi <= 0 or (hi - lo) / hi < params.heading_min_contrast:
        return yaw0, False
    # sub-step peak: a parabola through the best candidate and its two neighbours
    s0, s1, s2 = scores[k - 1], scores[k], scores[k + 1]
    den = s0 - 2.0 * s1 + s2
    frac = 0.5 * (s0 - s2) / den if den < 0 else 0.0
    step = offsets[1] - offsets[0]
    return float(wrap_yaw(yaw0 + offsets[k] + np.clip(frac, -0.5, 0.5) * step)), True


def fit_headings(xyz: np.ndarray, boxes: np.ndarray, params: TrackingParams | None = None,
                 floors=None) -> tuple[np.ndarray, np.ndarray]:
    """``fit_heading`` for each of the (M, 7) ``boxes``: (M,) yaws and (M,) sure flags."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    floors = np.full(boxes.shape[0], -np.inf) if floors is None else np.asarray(floors, float)
    out = [fit_heading(xyz, b, params, f) for b, f in zip(boxes, floors)]
    yaws = np.array([y for y, _ in out], dtype=np.float64)
    sure = np.array([ok for _, ok in out], dtype=bool)
    return yaws, sure


def travel_heading(yaw, velocity, min_speed: float) -> np.ndarray:
    """Yaws turned by pi where the object moves (speed >= ``min_speed``) against its heading.

    yaw: (M,); velocity: (M, 2) in the same frame's axes (ego motion removed). A yaw more than
    90 degrees away from the direction of travel points the box's front backwards: a vehicle
    drives forwards.
    """
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    v = np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
    speed = np.hypot(v[:, 0], v[:, 1])
    travel = np.arctan2(v[:, 1], v[:, 0])
    backwards = (speed >= min_speed) & (np.abs(wrap_yaw(yaw - travel)) > np.pi / 2)
    return np.where(backwards, wrap_yaw(yaw + np.pi), yaw)
