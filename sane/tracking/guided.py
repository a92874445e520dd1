"""Carry every box of frame t to frame t+1: motion model, greedy search, backtracking, refinement.

This is the entry point the platform and the benchmark use, for a whole frame at once (boxes of
one frame interact: backtracking keeps them apart). The steps of ``method="guided"``:

1. predict every box with its Kalman filter (``sane.tracking.motion``);
2. greedy search (Algorithm 2) around each prediction, in a window of 3 sigma of the filter's
   position uncertainty (between ``min_padding`` and ``padding``);
3. backtracking (Algorithm 3) along the search paths until no two boxes overlap;
4. refinement: the search again with a much smaller padding and stride, then backtracking again;
5. a Kalman-style blend of prediction and searched position (``search_std``): a track whose
   motion is well known is only nudged by the points, a new track follows them; the blend is
   backtracked too, towards the (overlap-free) searched boxes.

Locked boxes: ``locked[i]`` True means ``prev_boxes[i]`` is already final for the next frame (the
annotator finalised it there, in the next frame's LiDAR frame). It is returned exactly as given
and blocks the other boxes; its history is not used. ``obstacles`` are further final boxes of the
next frame (e.g. new objects) that block but are not returned.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes, wrap_yaw
from sane.errors import InputError
from sane.tracking.backtrack import backtrack
from sane.tracking.motion import predict_boxes
from sane.tracking.params import TrackingParams
from sane.tracking.pointgrid import GRID_MIN_BOXES, PointGrid
from sane.tracking.search import greedy_search

METHODS = ("copy", "motion", "guided")


def _locked_mask(locked, m: int) -> np.ndarray:
    if locked is None:
        return np.zeros(m, dtype=bool)
    arr = np.asarray(locked)
    if arr.dtype == bool:
        if arr.shape != (m,):
            raise InputError(f"locked mask must have shape ({m},), got {arr.shape}")
        return arr.copy()
    mask = np.zeros(m, dtype=bool)  # a list of indices
    idx = arr.astype(np.int64).reshape(-1)
    if idx.size and (idx.min() < -m or idx.max() >= m):
        raise InputError(f"locked index out of range for {m} boxes")
    mask[idx] = True
    return mask


def _exact(raw, valid: np.ndarray) -> np.ndarray:
    """The caller's boxes bit for bit where their yaw was already wrapped (locked boxes and
    copies must come back exactly as given), the validated ones elsewhere."""
    arr = np.asarray(raw, dtype=np.float64).reshape(valid.shape)
    ok = (arr[:, 6] >= -np.pi) & (arr[:, 6] < np.pi)
    return np.where(ok[:, None], arr, valid)


def _points(points_next) -> np.ndarray:
    pts = np.asarray(points_next)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {pts.shape}")
    return pts


def motion_only(
    prev_boxes,
    history=None,
    pose_prev=None,
    pose_next=None,
    params: TrackingParams | None = None,
    locked=None,
    *,
    time_prev: float | None = None,
    time_next: float | None = None,
    prev_std=None,
) -> np.ndarray:
    """The plain motion model: every unlocked box predicted into the next frame, nothing else."""
    prev = as_boxes(prev_boxes, name="prev_boxes")
    exact = _exact(prev_boxes, prev)
    lock = _locked_mask(locked, prev.shape[0])
    out = predict_boxes(
        prev, history, pose_prev, pose_next, params,
        time_prev=time_prev, time_next=time_next, prev_std=prev_std,
    )
    out[lock] = exact[lock]
    return out


def track_next_frame(
    prev_boxes,
    history,
    points_next,
    pose_prev=None,
    pose_next=None,
    params: TrackingParams | None = None,
    locked=None,
    method: str = "guided",
    *,
    time_prev: float | None = None,
    time_next: float | None = None,
    obstacles=None,
    prev_std=None,
) -> np.ndarray:
    """(M, 7) boxes of frame t+1 (its LiDAR frame) for the (M, 7) ``prev_boxes`` of frame t.

    history: None or, per box, its earlier observations, oldest first (``Observation``, a (7,)
    box, or a tuple (box, time, pose); see ``sane.tracking.history``). Frame t itself comes from
    prev_boxes, pose_prev and time_prev. points_next: (N, >=3) points of frame t+1. Poses are
    world_from_lidar (4x4) or None (the motion model then runs in the sensor frame).
    method: "copy" (boxes unchanged), "motion" (motion model alone) or "guided" (motion model,
    greedy search, backtracking, refinement, blend; see the module docstring).
    locked: (M,) bool mask or indices of boxes already final in the next frame (returned
    unchanged, block the others). obstacles: (L, 7) more final boxes of the next frame that block
    but are not returned. prev_std: position std of
    prev_boxes when they are unconfirmed proposals (``TrackingParams.proposal_std``); None for
    annotated boxes.
    """
    if method not in METHODS:
        raise InputError(f"unknown tracking method {method!r}; expected one of {METHODS}")
    params = params or TrackingParams()
    prev = as_boxes(prev_boxes, name="prev_boxes")
    exact = _exact(prev_boxes, prev)
    m = prev.shape[0]
    lock = _locked_mask(locked, m)
    if method == "copy" or m == 0:
        return exact
    pred, std = predict_boxes(
        prev, history, pose_prev, pose_next, params,
        time_prev=time_prev, time_next=time_next, prev_std=prev_std, return_std=True,
    )
    pred[lock] = exact[lock]
    if method == "motion":
        return pred
    free = np.flatnonzero(~lock)
    xyz = PointGrid(_points(points_next), use_grid=free.size >= GRID_MIN_BOXES)
    fixed = [exact[lock]]
    if obstacles is not None:
        fixed.append(as_boxes(obstacles, name="obstacles"))
    fixed = np.vstack(fixed)

    # 1) greedy search around each prediction (step 2 above)
    if params.adaptive_padding:
        pads = np.clip(params.padding_sigmas * std, params.min_padding, params.padding)
    else:
        pads = np.full(m, params.padding)
    results = {i: greedy_search(xyz, pred[i], params, padding=pads[i]) for i in free}
    # 2) backtracking along the recorded search paths
    boxes, _ = backtrack([results[i].path for i in free], fixed, params)
    out = pred.copy()
    out[free] = boxes
    # 3) refinement: the search again with a much smaller padding, then keep boxes apart again
    if params.refine:
        paths = []
        for i in free:
            if results[i].fell_back:
                paths.append(out[i][None, :])
                continue
            first = results[i]
            local = first.crop_points if first.covers(out[i], params.refine_padding) else xyz
            r = greedy_search(
                local, out[i], params, padding=params.refine_padding,
                stride=params.refine_stride, floor=first.floor,
            )
            paths.append(r.path)
        boxes, _ = backtrack(paths, fixed, params)
        out[free] = boxes
    # 4) blend with the prediction, weighted by the two uncertainties (step 5 above)
    if params.search_std > 0 and free.size:
        fused = blend(pred[free], out[free], std[free], params.search_std)
        # walking back from the blend leads to the searched boxes, which are already apart
        paths = [np.vstack([a, b]) for a, b in zip(out[free], fused)]
        boxes, _ = backtrack(paths, fixed, params)
        out[free] = boxes
    return out


def blend(pred: np.ndarray, searched: np.ndarray, pred_std, search_std: float) -> np.ndarray:
    """Kalman-style blend of predicted and searched boxes (centre x, y and yaw).

    The searched box is read as a measurement of the position with std ``search_std``; the
    prediction has the filter's std. A track whose motion is well known (small std) is only
    nudged by the points, a new track (large std) takes the searched position.
    """
    s2 = np.asarray(pred_std, dtype=np.float64) ** 2
    w = s2 / (s2 + float(search_std) ** 2)
    out = searched.copy()
    out[:, :2] = pred[:, :2] + w[:, None] * (searched[:, :2] - pred[:, :2])
    out[:, 6] = wrap_yaw(pred[:, 6] + w * wrap_yaw(searched[:, 6] - pred[:, 6]))
    return out
