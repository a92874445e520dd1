"""Carry boxes frame by frame to the end of a task, forward or backward, and say where they stop.

``carry_to_end`` runs guided tracking one frame at a time over the frames it is given, in the
order given (forward: t+1, t+2, ...; backward: t-1, t-2, ... with their own poses and times; the
motion model runs backward in time just as well). Each track goes on until one step tells it to
stop, and that step's box is not kept:

- ``left``: the carried box holds fewer than ``stop_min_points`` points (the object left the
  field of view or is hidden), or the search found too few points to place it;
- ``out_of_range``: the box is farther than ``stop_max_range`` from the sensor;
- ``unsure``: the fit is not to be trusted: the box holds fewer than ``stop_count_ratio`` of the
  track's recent median count (an occlusion, or it slid onto something else), or the search
  moved it more than ``stop_max_shift`` from the motion prediction (it jumped to another object);
- ``end``: the frames ran out first.

Frames are consumed lazily (a generator that loads points on demand works), and the carry stops
reading once every track has stopped. Without a pose on the start frame, on a frame visited or in
the history, the carry runs in the sensor frame (``sane.tracking.egoframe``; the result's ``frame``
says which).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import as_boxes
from sane.errors import InputError
from sane.tracking.egoframe import SENSOR, WORLD, has_pose
from sane.tracking.guided import METHODS, track_next_frame
from sane.tracking.history import Observation, as_track
from sane.tracking.params import TrackingParams

STOP_REASONS = ("end", "left", "out_of_range", "unsure")
_RECENT = 5  # frames whose median count the unsure test compares with


@dataclass
class CarryResult:
    """What ``carry_to_end`` carried: per visited frame and track, the box or NaN."""

    boxes: np.ndarray  # (S, M, 7): box of track m in the s-th frame visited; NaN once it stopped
    counts: np.ndarray  # (S, M) points inside each kept box (-1 where none)
    carried: np.ndarray  # (M,) frames each track was carried (its boxes are boxes[:carried[m], m])
    reasons: list[str]  # (M,) why each track stopped (``STOP_REASONS``)
    messages: list[str]  # (M,) the same in words, with the frame where it stopped
    stopped_at: np.ndarray  # (M,) index s of the frame where the track stopped (S if "end")
    frames: int = 0  # frames visited (S)
    extra: dict = field(default_factory=dict)
    frame: str = SENSOR  # "world": every pose involved was known (ego motion taken out); else "sensor"

    def track_boxes(self, m: int) -> np.ndarray:
        """(carried[m], 7) the kept boxes of track ``m``, in the order the frames were visited."""
        return self.boxes[: int(self.carried[m]), m].copy()


def _frame_fields(frame):
    """(points, pose, time, obstacles) of one frame item: a dict or a tuple (points[, pose[, time]])."""
    if isinstance(frame, dict):
        points, pose, time = frame.get("points"), frame.get("pose"), frame.get("time")
        obstacles = frame.get("obstacles")
    elif isinstance(frame, (tuple, list)) and 1 <= len(frame) <= 4:
        points, pose, time, obstacles = (tuple(frame) + (None, None, None))[:4]
    else:
        raise InputError("each frame must be a dict {points, pose, time, obstacles} or a tuple")
    if callable(points):
        points = points()
    if points is None:
        raise InputError("a frame to carry into has no points")
    return points, pose, None if time is None else float(time), obstacles


def carry_to_end(
    start_boxes,
    frames,
    *,
    history=None,
    pose_start=None,
    time_start: float | None = None,
    params: TrackingParams | None = None,
    method: str = "guided",
    max_frames: int | None = None,
    sizes=None,
) -> CarryResult:
    """Carry the (M, 7) ``start_boxes`` (annotated, in the start frame's LiDAR frame) through
    ``frames`` one at a time until each track stops (see the module docstring).

    frames: an iterable of the frames to visit in order, each a dict ``{"points", "pose", "time",
    "obstacles"}`` or a tuple ``(points, pose, time)``; points (N, >=3) or a callable returning
    them (called once, when the frame is reached); pose world_from_lidar or None; obstacles
    (L, 7) boxes already final in that frame that block the carried ones. history: per track, the
    observations before the start frame in visiting order (for a backward carry: the later
    frames, latest visited last), as for ``track_next_frame``. sizes: (M, 3) sizes to give the
    carried boxes (the tracks' sizes), default each start box's own. max_frames: stop reading
    after this many frames.
    """
    if method not in METHODS or method == "copy":
        raise InputError(f"carry_to_end needs method 'motion' or 'guided', got {method!r}")
    params = params or TrackingParams()
    start = as_boxes(start_boxes, name="start_boxes")
    m = start.shape[0]
    hist = [as_track(h) for h in history] if history is not None else [[] for _ in range(m)]
    if len(hist) != m:
        raise InputError(f"history has {len(hist)} tracks for {m} boxes")
    size = None if sizes is None else np.asarray(sizes, dtype=np.float64).reshape(m, 3)
    rows: list[np.ndarray] = []
    count_rows: list[np.ndarray] = []
    active = np.ones(m, dtype=bool)
    reasons = ["end"] * m
    messages = [""] * m
    stopped_at = np.full(m, -1, dtype=np.int64)
    prev = start.copy()
    pose_prev, time_prev = pose_start, time_start
    seen: list[list[int]] = [[] for _ in range(m)]
    posed = has_pose(pose_start) and all(has_pose(o.pose) for h in hist for o in h)
    s = 0
    for frame in frames:
        if not active.any() or (max_frames is not None and s >= int(max_frames)):
            break
        points, pose, time, obstacles = _frame_fields(frame)
        posed = has_pose(pose) and posed
        idx = np.flatnonzero(active)
        boxes, info = track_next_frame(
            prev[idx], [hist[i] for i in idx], points, pose_prev, pose, params, method=method,
            time_prev=time_prev, time_next=time, obstacles=obstacles,
            prev_std=None if s == 0 else params.proposal_std,
            sizes=None if size is None else size[idx], return_info=True,
        )
        row = np.full((m, 7), np.nan)
        crow = np.full(m, -1, dtype=np.int64)
        for k, i in enumerate(idx):
            reason, why = _stop(boxes[k], info, k, seen[i], params, method)
            if reason is not None:
                active[i], reasons[i], stopped_at[i] = False, reason, s
                messages[i] = f"stopped at frame {s + 1} of the carry: {why}"
                continue
            row[i], crow[i] = boxes[k], info.counts[k]
            seen[i].append(int(info.counts[k]))
            # the box carried from is history now: annotated at the start, a proposal after
            hist[i].append(Observation(prev[i], time_prev, pose_prev, None if s == 0 else params.proposal_std))
        prev = np.where(np.isnan(row), prev, row)
        pose_prev, time_prev = pose, time
        rows.append(row)
        count_rows.append(crow)
        s += 1
    boxes_out = np.array(rows).reshape(s, m, 7) if rows else np.zeros((0, m, 7))
    counts_out = np.array(count_rows).reshape(s, m) if count_rows else np.zeros((0, m), dtype=np.int64)
    carried = np.array([int(np.isfinite(boxes_out[:, i, 0]).sum()) for i in range(m)], dtype=np.int64)
    for i in range(m):
        if stopped_at[i] < 0:
            stopped_at[i] = s
            messages[i] = f"carried through all {s} frames"
    return CarryResult(boxes_out, counts_out, carried, reasons, messages, stopped_at, s,
                       frame=WORLD if posed else SENSOR)


def _stop(box, info, k: int, seen: list[int], params: TrackingParams, method: str):
    """(reason, words) when the step's box ``k`` must not be kept, else (None, "")."""
    rng = float(np.hypot(box[0], box[1]))
    if rng > params.stop_max_range:
        return "out_of_range", f"the box is {rng:.0f} m away (more than {params.stop_max_range:g} m)"
    count = int(info.counts[k])
    if (method == "guided" and bool(info.fell_back[k])) or count < params.stop_min_points:
        return "left", f"only {count} points in the box (the object left or is hidden)"
    if seen:
        ref = float(np.median(seen[-_RECENT:]))
        if count < params.stop_count_ratio * ref:
            return "unsure", f"{count} points in the box against about {ref:.0f} before"
    shift = float(info.shift[k])
    if method == "guided" and shift > params.stop_max_shift:
        return "unsure", f"the search moved the box {shift:.1f} m from the motion prediction"
    return None, ""
