"""One track refined from all of its frames, as an offboard labeller does (3DAL's idea, our parts).

A single frame sees an object from one side; the track sees it from many. So, per track:

1. **One class**: the detections' classes voted by score.
2. **One size** for a rigid object (not a pedestrian): the size of its best-seen frames
   (``sane.tracking.size.track_size``), and at least what most of its frames' returns show of it
   (the object's points read in its own frame, frame by frame: a car the ego passes shows its whole
   length on some frames); each frame's box takes it **keeping its near faces**, the faces the
   scanner saw and the detection measured (the unseen ones move).
3. **A smoothed trajectory**: the centres, in the world frame where every frame has a pose (else
   the sensor frame, ``sane.tracking.egoframe``), fitted by a local line around each frame (a
   constant velocity over ``SMOOTH_WINDOW`` frames each side, a triangle kernel, each frame weighted
   by its detection's score; a frame the linker filled in weighs ``FILLED_WEIGHT``).
4. **The heading**: where the object moves (``MOVE_MIN_DISPLACEMENT`` over the track), along its
   smoothed velocity; in the sensor frame only the line (the ego's own motion hides the direction),
   the front then from the detections. A parked object gets one heading, the detections' line
   (their circular mean modulo pi, weighted by points) and their majority front.
5. **A confidence** from the evidence: the mean score of its detections times ``1 - exp(-n / 3)``
   for n detected frames (one frame 0.28 of its score, three 0.63, ten 0.96).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, transform_boxes, wrap_yaw
from sane.errors import InputError
from sane.tracking.egoframe import WORLD, motion_frame
from sane.tracking.size import track_size

SMOOTH_WINDOW = 3  # frames each side of the local line
FILLED_WEIGHT = 0.2  # weight of a frame the linker filled in (no detection there)
MOVE_MIN_DISPLACEMENT = 2.0  # m between the smoothed ends of a track that moves
MOVE_MIN_SPEED = 1.0  # m/s: below it the velocity says nothing about the heading
EVIDENCE_FRAMES = 3.0  # detected frames for 1 - 1/e of the full confidence
NON_RIGID = ("Pedestrian",)
EXTENT_QUANTILE = 0.8  # a rigid object is at least this quantile of its frames' shown extents


@dataclass
class RefinedTrack:
    boxes: np.ndarray  # (T, 7), each in its frame's LiDAR frame
    class_name: str
    confidence: float
    moving: bool
    frame: str  # "world" or "sensor": where the trajectory was smoothed


def vote_class(classes, scores, detected) -> str:
    """The class with the most score among the detected frames (all frames when none is)."""
    use = np.asarray(detected, dtype=bool)
    if not use.any():
        use = np.ones(len(classes), dtype=bool)
    totals: dict[str, float] = {}
    for c, s, u in zip(classes, scores, use):
        if u:
            totals[c] = totals.get(c, 0.0) + float(s) + 1e-6
    return max(sorted(totals), key=lambda c: totals[c])


def keep_near_faces(boxes: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(T, 7) boxes given ``size`` (l, w, h): along each axis whose near face the sensor (the LiDAR
    origin) sees, that face stays and the far one moves; the bottom stays on the ground."""
    b = as_boxes(boxes).copy()
    c, s = np.cos(b[:, 6]), np.sin(b[:, 6])
    sensor = np.column_stack([-(c * b[:, 0] + s * b[:, 1]), -(-s * b[:, 0] + c * b[:, 1])])  # in each box frame
    shift = np.zeros((b.shape[0], 2))
    for a in (0, 1):
        grow = size[a] - b[:, 3 + a]
        seen = np.abs(sensor[:, a]) > b[:, 3 + a] / 2.0
        shift[:, a] = np.where(seen, -np.sign(sensor[:, a]) * grow / 2.0, 0.0)
    b[:, 0] += c * shift[:, 0] - s * shift[:, 1]
    b[:, 1] += s * shift[:, 0] + c * shift[:, 1]
    b[:, 2] += (size[2] - b[:, 5]) / 2.0
    b[:, 3:6] = size
    return b


def smooth_positions(times: np.ndarray, xyz: np.ndarray, weights: np.ndarray,
                     window: int = SMOOTH_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) smoothed positions and (T, 3) velocities: a weighted local line around each frame."""
    t = np.asarray(times, dtype=np.float64)
    n = t.size
    pos, vel = np.asarray(xyz, dtype=np.float64).copy(), np.zeros((n, 3))
    w_all = np.maximum(np.asarray(weights, dtype=np.float64), 1e-6)
    for i in range(n):
        lo, hi = max(0, i - window), min(n, i + window + 1)
        k = w_all[lo:hi] * (1.0 - np.abs(np.arange(lo, hi) - i) / (window + 1.0))
        dt = t[lo:hi] - t[i]
        sw, st, stt = k.sum(), (k * dt).sum(), (k * dt * dt).sum()
        det = sw * stt - st * st
        y = xyz[lo:hi]
        sy, sty = (k[:, None] * y).sum(axis=0), (k[:, None] * dt[:, None] * y).sum(axis=0)
        if hi - lo < 2 or det <= 1e-12 * max(sw * stt, 1e-12):
            pos[i] = sy / sw
            continue
        pos[i] = (stt * sy - st * sty) / det
        vel[i] = (sw * sty - st * sy) / det
    return pos, vel


def _line_and_front(yaws: np.ndarray, weights: np.ndarray) -> float:
    """One heading from many: their line (circular mean of 2 yaw) and the front most of them face."""
    w = np.maximum(np.asarray(weights, dtype=np.float64), 1e-6)
    line = 0.5 * np.arctan2((w * np.sin(2 * yaws)).sum(), (w * np.cos(2 * yaws)).sum())
    front = (w * np.cos(yaws - line)).sum()
    return float(wrap_yaw(line if front >= 0 else line + np.pi))


def _align(yaw: np.ndarray, line: np.ndarray) -> np.ndarray:
    """``line`` turned by pi where it points against ``yaw`` (a line has no front)."""
    flip = np.cos(line - yaw) < 0
    return wrap_yaw(np.where(flip, line + np.pi, line))


def observed_extents(points: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(2,) the extent of an object's own returns in one frame (``points``, (N, >=2): its segmented
    points, no ground) along its box's length and width (NaN with fewer than two)."""
    b = np.asarray(box, dtype=np.float64).reshape(7)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, np.asarray(points).shape[-1] if np.size(points) else 3)
    if pts.shape[0] < 2:
        return np.full(2, np.nan)
    c, s = np.cos(b[6]), np.sin(b[6])
    d = pts[:, :2] - b[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return local.max(axis=0) - local.min(axis=0)


def refine_track(boxes, scores, classes, detected=None, counts=None, poses=None, times=None,
                 extents=None) -> RefinedTrack:
    """Refine one track: (T, 7) ``boxes`` (each in its frame's LiDAR frame, time order), their
    detection ``scores`` and ``classes``, ``detected`` (False where the linker filled a gap),
    ``counts`` of points inside each, the frames' world_from_lidar ``poses`` (None where missing)
    and ``times`` (s; default 10 Hz). ``extents`` (T, 2): what each frame's returns show of the
    length and width (``observed_extents``; NaN where unknown): a rigid object is at least as long
    and wide as most of its frames show it (``EXTENT_QUANTILE``), whatever its best frames' boxes say."""
    b = as_boxes(boxes)
    n = b.shape[0]
    if n == 0:
        raise InputError("a track needs at least one box")
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if scores.shape[0] != n or len(classes) != n:
        raise InputError(f"a track of {n} boxes needs {n} scores and classes")
    det = np.ones(n, dtype=bool) if detected is None else np.asarray(detected, dtype=bool).reshape(-1)
    cnt = None if counts is None else np.asarray(counts, dtype=np.float64).reshape(-1)
    t = np.arange(n) * 0.1 if times is None else np.asarray(times, dtype=np.float64).reshape(-1)
    pose_list = [None] * n if poses is None else list(poses)
    cls = vote_class(classes, scores, det)
    # 2. one size, near faces kept (in each LiDAR frame, where the sensor is the origin)
    if cls in NON_RIGID:
        size = np.median(b[det if det.any() else slice(None), 3:6], axis=0)
    else:
        pick = det if det.any() else np.ones(n, dtype=bool)
        size = track_size(b[pick], None if cnt is None else cnt[pick])
        if extents is not None:
            seen = np.asarray(extents, dtype=np.float64).reshape(n, 2)[pick]
            if np.isfinite(seen).all(axis=1).any():
                shown = np.nanpercentile(seen[np.isfinite(seen).all(axis=1)], 100 * EXTENT_QUANTILE, axis=0)
                size = size.copy()
                size[:2] = np.maximum(size[:2], shown)
    sized = keep_near_faces(b, size)
    # 3. the trajectory, in the world where every frame has a pose
    frame = motion_frame(pose_list)
    world = frame == WORLD
    moved = np.vstack([transform_boxes(sized[i], pose_list[i]) for i in range(n)]) if world else sized.copy()
    weights = np.where(det, scores, FILLED_WEIGHT * np.minimum(scores, 1.0))
    pos, vel = smooth_positions(t, moved[:, :3], weights)
    # 4. the heading: the motion where it moves, else the detections' one line and front
    moving = bool(n >= 2 and np.hypot(*(pos[-1, :2] - pos[0, :2])) >= MOVE_MIN_DISPLACEMENT)
    obs_w = weights * (1.0 if cnt is None else np.maximum(cnt, 1.0))
    if moving:
        speed = np.hypot(vel[:, 0], vel[:, 1])
        along = np.arctan2(vel[:, 1], vel[:, 0])
        fast = speed >= MOVE_MIN_SPEED
        if not fast.any():
            yaw = np.full(n, _line_and_front(moved[:, 6], obs_w))
        else:
            idx = np.flatnonzero(fast)  # a slow frame takes the nearest fast one's direction
            along = along[idx[np.abs(np.arange(n)[:, None] - idx[None, :]).argmin(axis=1)]]
            if world:
                yaw = along
            else:  # relative motion: its line only; the front from the detections
                yaw = _align(np.full(n, _line_and_front(moved[:, 6], obs_w)), along)
    else:
        yaw = np.full(n, _line_and_front(moved[:, 6], obs_w))
    moved[:, :3] = pos
    moved[:, 6] = wrap_yaw(yaw)
    out = np.vstack([transform_boxes(moved[i], np.linalg.inv(pose_list[i])) for i in range(n)]) if world else moved
    out[:, 3:6] = size
    confidence = float(scores[det].mean() * (1.0 - np.exp(-det.sum() / EVIDENCE_FRAMES))) if det.any() else 0.0
    return RefinedTrack(out, cls, confidence, moving, frame)
