"""Carry every box of frame t to frame t+1: motion model, greedy search, backtracking, refinement.

This is the entry point the platform and the benchmark use, for a whole frame at once (boxes of
one frame interact: backtracking keeps them apart). The steps of ``method="guided"``:

1. predict every box with its Kalman filter (``sane.tracking.motion``);
2. greedy search (Algorithm 2) around each prediction, in a window of 3 sigma of the filter's
   position uncertainty (between ``min_padding`` and ``padding``);
3. backtracking (Algorithm 3) along the search paths until no two boxes overlap;
4. heading: the yaw re-fitted on the tracked points in a window around the prediction
   (``sane.tracking.heading``), blended with the predicted yaw by their uncertainties;
5. refinement: the search again with a much smaller padding and stride, then backtracking again;
6. a Kalman-style blend of prediction and searched position (``search_std``): a track whose
   motion is well known is only nudged by the points, a new track follows them; the blend is
   backtracked too, towards the (overlap-free) searched boxes;
7. the direction of travel: a box whose filter (world frame) knows the object moves against its
   heading is turned by pi (a vehicle drives forwards).

Sizes: a rigid object keeps exactly the size it was given (``TrackingParams.rigid_size``), or the
``sizes`` the caller passes (e.g. the track's size from ``sane.tracking.size.track_size``); its
height grows where the points of the next frame show more of it (``sane.tracking.height``: motion
and guided, bottom kept, never lower).

Locked boxes: ``locked[i]`` True means ``prev_boxes[i]`` is already final for the next frame (the
annotator finalised it there, in the next frame's LiDAR frame). It is returned exactly as given
and blocks the other boxes; its history is not used. ``obstacles`` are further final boxes of the
next frame (e.g. new objects) that block but are not returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, points_in_boxes, wrap_yaw
from sane.errors import InputError
from sane.iou import boxes_overlap
from sane.tracking.backtrack import backtrack
from sane.tracking.heading import fit_heading, travel_heading
from sane.tracking.height import follow_top
from sane.tracking.motion import Prediction, predict_tracks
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
    params = params or TrackingParams()
    pred = predict_tracks(
        prev, history, pose_prev, pose_next, params,
        time_prev=time_prev, time_next=time_next, prev_std=prev_std,
    )
    out = pred.boxes
    if params.rigid_size:
        out[:, 3:6] = prev[:, 3:6]
    out[lock] = exact[lock]
    return out


@dataclass
class StepInfo:
    """How sure one guided step is of each box (``track_next_frame(..., return_info=True)``)."""

    counts: np.ndarray  # (M,) non-ground points inside each returned box
    fell_back: np.ndarray  # (M,) bool: too few points, the motion prediction was kept
    heading_fitted: np.ndarray  # (M,) bool: the yaw was re-fitted on the points
    shift: np.ndarray  # (M,) distance (m) between the motion prediction and the returned box
    predicted: np.ndarray  # (M, 7) the motion model's boxes
    pred_std: np.ndarray  # (M,) their position std (m)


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
    sizes=None,
    return_info: bool = False,
):
    """(M, 7) boxes of frame t+1 (its LiDAR frame) for the (M, 7) ``prev_boxes`` of frame t.

    history: None or, per box, its earlier observations, oldest first (``Observation``, a (7,)
    box, or a tuple (box, time, pose); see ``sane.tracking.history``). Frame t itself comes from
    prev_boxes, pose_prev and time_prev. points_next: (N, >=3) points of frame t+1. Poses are
    world_from_lidar (4x4) or None (the motion model then runs in the sensor frame).
    method: "copy" (boxes unchanged), "motion" (motion model alone) or "guided" (motion model,
    greedy search, backtracking, heading fit, refinement, blend; see the module docstring); with
    both of the latter a box's top rises to its points where they reach above it.
    locked: (M,) bool mask or indices of boxes already final in the next frame (returned
    unchanged, block the others). obstacles: (L, 7) more final boxes of the next frame that block
    but are not returned. prev_std: position std of
    prev_boxes when they are unconfirmed proposals (``TrackingParams.proposal_std``); None for
    annotated boxes. sizes: None (each box keeps its own size) or (M, 3) l, w, h to give the
    carried boxes (a track's size, ``sane.tracking.size.track_size``).

    Backward (frame t to t-1): pass the later frames' observations as the history, in the order
    they were visited (times decreasing), the current frame as "prev" and the earlier frame as
    "next" (its pose and time); nothing else changes.

    With ``return_info`` also a ``StepInfo`` (per box: points inside, fell back, heading fitted,
    shift from the prediction) that ``carry_to_end`` reads to decide where to stop.
    """
    if method not in METHODS:
        raise InputError(f"unknown tracking method {method!r}; expected one of {METHODS}")
    params = params or TrackingParams()
    prev = as_boxes(prev_boxes, name="prev_boxes")
    exact = _exact(prev_boxes, prev)
    m = prev.shape[0]
    lock = _locked_mask(locked, m)
    size = None if sizes is None else np.asarray(sizes, dtype=np.float64)
    if size is not None and size.shape != (m, 3):
        raise InputError(f"sizes must have shape ({m}, 3), got {size.shape}")
    if method == "copy" or m == 0:
        out = exact.copy()
        if size is not None:
            out[~lock, 3:6] = size[~lock]
        if not return_info:
            return out
        return out, _copy_info(out, points_next, method, params)
    pred = predict_tracks(
        prev, history, pose_prev, pose_next, params,
        time_prev=time_prev, time_next=time_next, prev_std=prev_std,
    )
    if size is not None:
        pred.boxes[:, 3:6] = size
    elif params.rigid_size:
        pred.boxes[:, 3:6] = prev[:, 3:6]
    pred.boxes[lock] = exact[lock]
    if method == "motion":
        out, _ = follow_top(_points(points_next), pred.boxes, params, mask=~lock)
        if not return_info:
            return out
        return out, _copy_info(out, points_next, method, params, pred)
    fixed = [exact[lock]]
    if obstacles is not None:
        fixed.append(as_boxes(obstacles, name="obstacles"))
    out, info = guide_boxes(pred, points_next, params, lock=lock, fixed=np.vstack(fixed))
    out, _ = follow_top(_points(points_next), out, params, mask=~lock)
    return (out, info) if return_info else out


def _copy_info(boxes, points_next, method, params, pred: Prediction | None = None) -> StepInfo:
    """Step info of the copy and motion methods: points inside each box, nothing searched."""
    m = boxes.shape[0]
    pts = _points(points_next)
    counts = points_in_boxes(pts[:, :3], boxes).sum(axis=0) if m else np.zeros(0, dtype=np.int64)
    std = pred.std if pred is not None else np.zeros(m)
    return StepInfo(counts.astype(np.int64), np.zeros(m, dtype=bool), np.zeros(m, dtype=bool),
                    np.zeros(m), boxes.copy(), std)


def guide_boxes(
    pred: Prediction,
    points,
    params: TrackingParams | None = None,
    *,
    lock=None,
    fixed=None,
) -> tuple[np.ndarray, StepInfo]:
    """Steps 2-7 of the module docstring for boxes the motion model (or an interpolation) put in
    a frame: ``pred.boxes`` (M, 7) with their position std ``pred.std`` (and yaw std, velocity,
    ``Prediction``), searched over that frame's ``points``. lock: (M,) mask of boxes returned
    as given (they block the others); fixed: (L, 7) boxes that block. Returns the boxes and a
    ``StepInfo``."""
    params = params or TrackingParams()
    boxes_in = np.asarray(pred.boxes, dtype=np.float64).reshape(-1, 7)
    m = boxes_in.shape[0]
    lock = np.zeros(m, dtype=bool) if lock is None else np.asarray(lock, dtype=bool)
    free = np.flatnonzero(~lock)
    fixed = np.zeros((0, 7)) if fixed is None else np.asarray(fixed, dtype=np.float64).reshape(-1, 7)
    std = np.asarray(pred.std, dtype=np.float64).reshape(m)
    xyz = PointGrid(_points(points), use_grid=free.size >= GRID_MIN_BOXES)

    # 1) greedy search around each prediction
    if params.adaptive_padding:
        pads = np.clip(params.padding_sigmas * std, params.min_padding, params.padding)
    else:
        pads = np.full(m, params.padding)
    results = {i: greedy_search(xyz, boxes_in[i], params, padding=pads[i]) for i in free}
    # 2) backtracking along the recorded search paths
    boxes, _ = backtrack([results[i].path for i in free], fixed, params)
    out = boxes_in.copy()
    out[free] = boxes
    # 3) heading: the yaw re-fitted on the tracked points and the direction of travel, each read
    #    as a measurement of the yaw and fused with the prediction by their uncertainties
    fitted = np.zeros(m, dtype=bool)
    searched = out.copy()  # apart from each other (as far as backtracking could separate them)
    if params.heading:
        fitted = _fuse_heading(out, results, free, pred, xyz, params, fixed)
        if fitted.any():  # a turned box may touch a neighbour: step back towards the searched one
            paths = [np.vstack([searched[i], out[i]]) for i in free]
            out[free], _ = backtrack(paths, fixed, params)
            # backtracking tolerates a sliver of overlap (``overlap_area``); a turn must not add one
            both = np.vstack([out, fixed])
            before = boxes_overlap(np.vstack([searched, fixed]))
            worse = (boxes_overlap(both) & ~before).any(axis=1)[:m] & fitted
            out[worse], fitted[worse] = searched[worse], False
    # 4) refinement: the search again with a much smaller padding, then keep boxes apart again
    final = {}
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
            final[i] = r
            # walking back may go on to the box before its heading was re-fitted
            paths.append(np.vstack([searched[i], r.path]) if fitted[i] else r.path)
        boxes, _ = backtrack(paths, fixed, params)
        out[free] = boxes
    # 5) blend with the prediction, weighted by the two uncertainties
    if params.search_std > 0 and free.size:
        # the search measures the place only as well as its points pin it: along and across the box,
        # how far it could slide and hold about as many points (``SearchResult.spread``)
        spread = np.array([results[i].spread if boxes_in[i, 3] >= params.heading_min_length else (0.0, 0.0)
                           for i in free]) if params.search_spread else None
        fused = blend(boxes_in[free], out[free], std[free], params.search_std, keep_yaw=fitted[free],
                      spread=spread)
        # walking back from the blend leads to the searched boxes, which are already apart
        paths = [np.vstack([a, b]) for a, b in zip(out[free], fused)]
        boxes, _ = backtrack(paths, fixed, params)
        out[free] = boxes
    # 6) the direction of travel decides which end is the front
    known, vel = _moving(pred, m, 4.0, 3)
    known &= ~lock
    if known.any():
        out[known, 6] = travel_heading(out[known, 6], vel[known], params.heading_min_speed)
    info = _guided_info(out, boxes_in, std, results, final, free, m, fitted)
    return out, info


def _moving(pred: Prediction, m: int, factor: float, min_obs: int) -> tuple[np.ndarray, np.ndarray]:
    """(M,) mask of tracks whose motion (world frame) is known to be more than noise, and (M, 2)
    their velocities."""
    vel = np.asarray(pred.velocity, dtype=np.float64).reshape(m, 2)
    vstd = np.asarray(pred.velocity_std, dtype=np.float64).reshape(m)
    known = np.asarray(pred.world, dtype=bool).reshape(m)
    known &= np.hypot(vel[:, 0], vel[:, 1]) > factor * vstd
    known &= np.asarray(pred.observations).reshape(m) >= min_obs
    return known, vel


def _fuse_heading(out, results, free, pred: Prediction, xyz, params: TrackingParams,
                  fixed=None) -> np.ndarray:
    """Re-estimate the yaw of the searched boxes ``out`` in place; (M,) mask of changed ones.

    Measurements of the yaw besides the prediction (std ``pred.yaw_std``): the L-shape fit on the
    tracked points (std ``heading_std``, vehicles only, see ``sane.tracking.heading``), and for a
    track that moves at ``heading_min_speed`` or more the direction of its world velocity (std
    ``heading_travel_std`` plus the velocity's own angular uncertainty), taken modulo pi so the
    history's front/back convention is kept (the flip is decided later, ``travel_heading``).
    """
    m = out.shape[0]
    changed = np.zeros(m, dtype=bool)
    ys2 = np.maximum(np.asarray(pred.yaw_std, dtype=np.float64).reshape(m), 1e-4) ** 2
    moving, vel = _moving(pred, m, 3.0, 2)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    vstd = np.asarray(pred.velocity_std, dtype=np.float64).reshape(m)
    past = pred.past
    for i in free:
        r = results[i]
        if r.fell_back:
            continue
        yaw0 = out[i, 6]
        num, den = 0.0, 1.0 / ys2[i]
        local = r.crop_points if r.covers(out[i], params.heading_margin) else xyz.crop(
            out[i], 0.5 * float(np.hypot(out[i, 3], out[i, 4])) + 2 * params.heading_margin)
        others = np.delete(out, i, axis=0) if fixed is None else np.vstack([np.delete(out, i, axis=0), fixed])
        if others.shape[0] and local.shape[0]:  # a neighbour's points tell nothing of this heading
            near = np.hypot(others[:, 0] - out[i, 0], others[:, 1] - out[i, 1]) < (
                0.5 * (np.hypot(others[:, 3], others[:, 4]) + np.hypot(out[i, 3], out[i, 4])) + params.heading_margin)
            if near.any():
                local = local[~points_in_boxes(local, others[near]).any(axis=1)]
        yaw, sure = fit_heading(local, out[i], params, r.floor)
        if sure:
            num += wrap_yaw(yaw - yaw0) / params.heading_std**2
            den += 1.0 / params.heading_std**2
        travel = None
        if params.heading_travel_std > 0 and moving[i] and speed[i] >= params.heading_min_speed:
            travel = (np.arctan2(vel[i, 1], vel[i, 0]), (vstd[i] / speed[i]) ** 2)
            if past is not None and np.all(np.isfinite(past[i])):
                chord = out[i, :2] - past[i]  # where the track went: the searched centre now
                length = float(np.hypot(*chord))  # against an earlier observation
                if length >= params.heading_min_chord:
                    travel = (np.arctan2(chord[1], chord[0]), (params.search_std * 2 / length) ** 2)
        if travel is not None:
            d = wrap_yaw(travel[0] - yaw0)
            d = wrap_yaw(d + np.pi) if abs(d) > np.pi / 2 else d  # modulo pi: keep the convention
            if abs(d) <= params.heading_max_turn:  # a sideways velocity is noise, not a turn
                s2 = params.heading_travel_std**2 + travel[1]
                num += d / s2
                den += 1.0 / s2
                sure = True
        if sure:
            out[i, 6] = wrap_yaw(yaw0 + num / den)
            changed[i] = True
    return changed


def _guided_info(out, boxes_in, std, results, final, free, m, fitted) -> StepInfo:
    counts = np.zeros(m, dtype=np.int64)
    fell = np.zeros(m, dtype=bool)
    for i in free:
        r = final.get(i, results[i])
        fell[i] = results[i].fell_back
        pts = r.crop_points
        if pts is None or pts.shape[0] == 0:
            continue
        b = out[i]
        dx, dy = pts[:, 0] - b[0], pts[:, 1] - b[1]
        c, s = np.cos(b[6]), np.sin(b[6])
        inside = (np.abs(dx * c + dy * s) <= b[3] / 2) & (np.abs(-dx * s + dy * c) <= b[4] / 2)
        inside &= np.abs(pts[:, 2] - b[2]) <= b[5] / 2
        counts[i] = int(inside.sum())
    shift = np.hypot(out[:, 0] - boxes_in[:, 0], out[:, 1] - boxes_in[:, 1])
    return StepInfo(counts, fell, fitted, shift, boxes_in.copy(), std.copy())


def blend(pred: np.ndarray, searched: np.ndarray, pred_std, search_std: float, keep_yaw=None,
          spread=None) -> np.ndarray:
    """Kalman-style blend of predicted and searched boxes (centre x, y and yaw).

    The searched box is read as a measurement of the position with std ``search_std``; the
    prediction has the filter's std. A track whose motion is well known (small std) is only
    nudged by the points, a new track (large std) takes the searched position. ``keep_yaw``:
    (M,) mask of boxes whose searched yaw is kept as it is (already a blend: a fitted heading).
    ``spread``: (M, 2) how far along and across its box each search could slide on its points
    (``SearchResult.spread``); the measurement std of that axis is then at least that.
    """
    s2 = np.asarray(pred_std, dtype=np.float64) ** 2
    m = pred.shape[0]
    sd = np.full((m, 2), float(search_std))
    if spread is not None:
        sd = np.maximum(sd, np.asarray(spread, dtype=np.float64).reshape(m, 2))
    w_axes = s2[:, None] / (s2[:, None] + sd**2)  # (M, 2): along and across the predicted box
    c, s = np.cos(pred[:, 6]), np.sin(pred[:, 6])
    d = searched[:, :2] - pred[:, :2]
    along, across = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
    along, across = along * w_axes[:, 0], across * w_axes[:, 1]
    out = searched.copy()
    out[:, 0] = pred[:, 0] + along * c - across * s
    out[:, 1] = pred[:, 1] + along * s + across * c
    w = s2 / (s2 + float(search_std) ** 2)
    yaw = wrap_yaw(pred[:, 6] + w * wrap_yaw(searched[:, 6] - pred[:, 6]))
    if keep_yaw is not None:
        yaw = np.where(np.asarray(keep_yaw, dtype=bool), searched[:, 6], yaw)
    out[:, 6] = yaw
    return out
