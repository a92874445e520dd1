"""A carried box's height follows its points: where the points inside its footprint show more of
the object than the box holds (a van boxed 1.90 m tall whose roof points stand at 2.00 m on the
next frame), its top rises to them; its bottom stays where it was (on the ground).

What counts as the object's top: the points over the footprint, from the box's bottom plus
``ground_margin`` up, that continue the body without a vertical gap wider than
``height_gap`` (or ``height_gap_per_metre`` times the range, far away where scan lines lie
farther apart; a branch or a sign above a car is separated from its roof by empty air), at most
``height_max_rise`` above the box's top. The new top is the second-highest of those above the old
top, and at least two must be there: one stray point (a reflection, a raindrop) moves nothing.

Only boxes with a vehicle's faces (``TrackingParams.heading_min_length`` long, the length from
which the tracker reads a heading off the points): a vehicle is rigid and its roof flat, so the
points above its box are roof the beams now reach. A person's or a rider's top is a head or an arm,
shown higher on one frame and lower on the next; raised and never lowered, such a box would only
climb (on KITTI tracking the effort benchmark's guided cyclists fell from mean IoU 0.781 to 0.740
when they were raised too: the taller box drew the search to what stood above them).

Only up, never down. A frame that shows less of an object says nothing about its height: the far
side of a roof drops out of the beams as a car drives away, a nearer car hides its lower half,
close up the top beam passes under a tall van's roof. A rigid object does not get lower, so the
tallest its points have shown stays. (A box drawn too tall is the worker's to fix; the tracker
would otherwise lower it on every frame that sees a little less of it.)
"""

from __future__ import annotations

import numpy as np

from sane.tracking.params import TrackingParams
from sane.tracking.pointgrid import GRID_MIN_BOXES, PointGrid


def follow_top(points, boxes, params: TrackingParams | None = None, mask=None) -> tuple[np.ndarray, np.ndarray]:
    """(M, 7) ``boxes`` with each top raised to its object's (see the module docstring), and the
    (M,) mask of boxes raised. ``points``: (N, >=3) of the boxes' frame; ``mask``: (M,) the boxes
    that may change (None: all). Off when ``params.height_follows_points`` is False."""
    params = params or TrackingParams()
    out = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    raised = np.zeros(out.shape[0], dtype=bool)
    if not params.height_follows_points or out.shape[0] == 0:
        return out, raised
    free = np.ones(out.shape[0], dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(-1)
    free = free & (out[:, 3] >= params.heading_min_length)  # vehicles: rigid, with a flat roof
    if isinstance(points, PointGrid):
        grid = points
    else:
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] < 3 or pts.shape[0] == 0:
            return out, raised
        grid = PointGrid(pts, use_grid=int(free.sum()) >= GRID_MIN_BOXES)
    for i in np.flatnonzero(free):
        top = _top(grid, out[i], params)
        if top is not None:
            bottom = out[i, 2] - out[i, 5] / 2.0
            out[i, 5] = top - bottom
            out[i, 2] = bottom + out[i, 5] / 2.0
            raised[i] = True
    return out, raised


def _top(grid: PointGrid, box: np.ndarray, params: TrackingParams) -> float | None:
    """The raised top of one box, or None when its points show no more of it."""
    bottom, top = box[2] - box[5] / 2.0, box[2] + box[5] / 2.0
    half = 0.5 * float(np.hypot(box[3], box[4]))
    p = grid.crop(box, half, bottom + params.ground_margin, top + params.height_max_rise)
    if p.shape[0] < 2:
        return None
    c, s = np.cos(box[6]), np.sin(box[6])
    dx, dy = p[:, 0] - box[0], p[:, 1] - box[1]
    over = (np.abs(dx * c + dy * s) <= box[3] / 2.0) & (np.abs(-dx * s + dy * c) <= box[4] / 2.0)
    zs = np.sort(p[over, 2])
    if np.count_nonzero(zs > top) < 2:
        return None
    # the body goes on above the top while each next point lies within the gap of the one below,
    # from the highest point the box holds (none: the box holds nothing of it, nothing to follow)
    k = int(np.searchsorted(zs, top, side="right")) - 1
    if k < 0:
        return None
    gap = max(params.height_gap, params.height_gap_per_metre * float(np.hypot(box[0], box[1])))
    breaks = np.flatnonzero(np.diff(zs[k:]) > gap)
    run = zs[k + 1:] if breaks.size == 0 else zs[k + 1:k + 1 + int(breaks[0])]
    if run.size < 2:
        return None
    new_top = float(run[-2])  # the second-highest: one stray point on top moves nothing
    return new_top if new_top > top + params.height_tolerance else None
