"""Keyframe interpolation: the worker fixes an object on frames a and b, the tool fills between.

The fill works in the world frame (every frame's pose, world_from_lidar, takes the ego motion
out), or in the sensor frame when any frame a..b has no pose (``sane.tracking.egoframe``; the
result's ``frame`` says which): the motion model with the two keyframes as its observations is a constant velocity and
constant yaw rate between them, so each frame between gets the box at its time on that path.
Each filled box is then refined by the guided search on its own frame's points (greedy search,
backtracking against the other boxes, heading fit, refinement, blend; ``guide_boxes``) with a
search window as wide as the path's uncertainty there: largest midway, as a path with a constant
acceleration ``accel_std`` drifts at most ``accel_std * T^2 / 8`` from the chord. The searched
position is blended with the path (``interpolation_search_std``). The boxes get one
size, the track's (``sane.tracking.size``), and are marked as interpolated. The path's own yaw
is trusted likewise: near a keyframe the fitted heading only nudges it (``path_yaw_std``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, transform_boxes, wrap_yaw
from sane.errors import InputError
from sane.tracking.egoframe import SENSOR, motion_frame
from sane.tracking.guided import guide_boxes
from sane.tracking.motion import Prediction
from sane.tracking.params import TrackingParams
from sane.tracking.size import box_point_counts, track_size


@dataclass
class InterpolationResult:
    """Boxes of frames a..b (keyframes included) for M tracks."""

    boxes: np.ndarray  # (F, M, 7) each in its own frame's LiDAR frame; rows 0 and F-1 the keyframes
    interpolated: np.ndarray  # (F, M) bool: True for the filled boxes, False for the keyframes
    path: np.ndarray  # (F, M, 7) the motion model's boxes before the search (LiDAR frames)
    sizes: np.ndarray  # (M, 3) the size given to every box of each track
    counts: np.ndarray  # (F, M) points in each filled box after the search (-1: not searched)
    frame: str = SENSOR  # the frame the path ran in: "world" (every frame a..b had a pose) or "sensor"


def _poses(poses, f: int):
    if poses is None:
        return [None] * f
    poses = list(poses)
    if len(poses) != f:
        raise InputError(f"interpolation needs {f} poses (frames a..b), got {len(poses)}")
    try:
        if motion_frame(poses) == SENSOR:
            return [None] * f  # one missing pose: the whole fill runs in the sensor frame
    except InputError:
        raise InputError("poses must be finite 4x4 world_from_lidar matrices") from None
    return [np.asarray(p, dtype=np.float64) for p in poses]


def _times(times, f: int, dt: float) -> np.ndarray:
    if times is None:
        return np.arange(f, dtype=np.float64) * dt
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size != f:
        raise InputError(f"interpolation needs {f} times (frames a..b), got {t.size}")
    d = np.diff(t)
    if not (np.all(d > 0) or np.all(d < 0)):
        raise InputError("frame times must be strictly monotonic from a to b")
    return t


def interpolate_path(box_a, box_b, poses=None, times=None, params: TrackingParams | None = None,
                     n_frames: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The motion model's boxes for frames a..b from the keyframe boxes alone.

    box_a, box_b: (M, 7) boxes of the same M tracks in the LiDAR frames of keyframes a and b.
    poses: F world_from_lidar matrices of frames a..b (None: the sensor frame); times: F times
    (None: ``params.dt`` apart); F from poses, times or ``n_frames``. Returns (F, M, 7) boxes in
    each frame's LiDAR frame (rows 0 and F-1 are box_a and box_b as given) and (F, M) position std
    (m) of the path. Box b is read in box a's front/back convention (a box turned by pi is the
    same box).
    """
    params = params or TrackingParams()
    a = as_boxes(box_a, name="box_a")
    b = as_boxes(box_b, name="box_b")
    if a.shape != b.shape:
        raise InputError(f"box_a and box_b must hold the same tracks, got {a.shape} and {b.shape}")
    f = n_frames or (len(poses) if poses is not None else (len(times) if times is not None else 0))
    if f < 2:
        raise InputError("interpolation needs frames a..b (at least 2)")
    pose = _poses(poses, f)
    t = _times(times, f, params.dt)
    wa = transform_boxes(a, pose[0]) if pose[0] is not None else a.copy()
    wb = transform_boxes(b, pose[-1]) if pose[-1] is not None else b.copy()
    dyaw = wrap_yaw(wb[:, 6] - wa[:, 6])
    dyaw = np.where(np.abs(dyaw) > np.pi / 2, wrap_yaw(dyaw + np.pi), dyaw)
    frac = (t - t[0]) / (t[-1] - t[0])  # (F,)
    path = wa[None] + frac[:, None, None] * (wb - wa)[None]
    path[:, :, 6] = wrap_yaw(wa[None, :, 6] + frac[:, None] * dyaw[None])
    out = np.empty_like(path)
    for k in range(f):
        out[k] = transform_boxes(path[k], np.linalg.inv(pose[k])) if pose[k] is not None else path[k]
    out[0], out[-1] = a, b
    span = abs(t[-1] - t[0])
    tau = np.abs(t - t[0])
    std = params.meas_pos_std + params.accel_std * tau * (span - tau) / 2.0
    return out, np.repeat(std[:, None], a.shape[0], axis=1)


def path_yaw_std(times, params: TrackingParams | None = None) -> np.ndarray:
    """(F,) yaw std (rad) of the interpolated path: the keyframes' own, growing to midway as a
    path with a constant yaw acceleration ``yaw_accel_std`` drifts from the constant turn."""
    params = params or TrackingParams()
    t = np.asarray(times, dtype=np.float64)
    span, tau = abs(t[-1] - t[0]), np.abs(t - t[0])
    return params.meas_yaw_std / 5.0 + params.yaw_accel_std * tau * (span - tau) / 2.0


def interpolate_boxes(
    box_a,
    box_b,
    poses=None,
    times=None,
    points=None,
    params: TrackingParams | None = None,
    *,
    sizes=None,
    keyframe_points=None,
    obstacles=None,
    refine: bool = True,
) -> InterpolationResult:
    """Fill the frames between keyframes a and b for M tracks (see the module docstring).

    box_a, box_b: (M, 7) boxes of the same tracks on keyframes a and b (their LiDAR frames).
    poses, times: per frame a..b (F of each; None: sensor frame / ``params.dt`` apart).
    points: F - 2 point clouds (N, >=3) of the frames between, in order (or callables returning
    them); None: the motion path alone. sizes: (M, 3) the tracks' sizes; default
    ``track_size`` over the two keyframe boxes, ranked by the points inside them when
    ``keyframe_points`` (points_a, points_b) are given, else by range. obstacles: F - 2 lists of
    (L, 7) boxes already final in the frames between, that the filled boxes must not overlap.
    refine: False skips the guided search (the motion path only).
    """
    params = params or TrackingParams()
    path, std = interpolate_path(box_a, box_b, poses, times, params,
                                 n_frames=None if points is None else len(points) + 2)
    f, m = path.shape[:2]
    a, b = path[0], path[-1]
    if sizes is None:
        counts = None
        if keyframe_points is not None:
            pa, pb = keyframe_points
            counts = np.stack([box_point_counts(pa, a), box_point_counts(pb, b)])
        sizes = np.array([track_size(np.stack([a[i], b[i]]), None if counts is None else counts[:, i])
                          for i in range(m)]).reshape(m, 3)
    sizes = np.asarray(sizes, dtype=np.float64).reshape(m, 3)
    boxes = path.copy()
    boxes[1:-1, :, 2] += (sizes[None, :, 2] - boxes[1:-1, :, 5]) / 2.0  # keep the bottom
    boxes[1:-1, :, 3:6] = sizes[None]
    guess = boxes.copy()
    counts_out = np.full((f, m), -1, dtype=np.int64)
    if refine and points is not None and m:
        search = params.replace(search_std=params.interpolation_search_std)
        if len(points) != f - 2:
            raise InputError(f"interpolation needs {f - 2} point clouds (frames between), got {len(points)}")
        pose = _poses(poses, f)
        t = _times(times, f, params.dt)
        world = pose[0] is not None
        vel_world = _path_velocity(path, pose, t)
        ystd = path_yaw_std(t, params)
        for k in range(1, f - 1):
            pts = points[k - 1]
            pts = pts() if callable(pts) else pts
            vel = vel_world if not world else vel_world @ np.linalg.inv(pose[k])[:2, :2].T
            pred = Prediction(
                boxes=boxes[k].copy(), std=std[k].copy(), yaw_std=np.full(m, ystd[k]),
                velocity=vel, velocity_std=np.full(m, 0.2), world=np.full(m, world),
                observations=np.full(m, 2), past=None,
            )
            fixed = None
            if obstacles is not None and obstacles[k - 1] is not None:
                fixed = as_boxes(obstacles[k - 1], name="obstacles")
            boxes[k], info = guide_boxes(pred, pts, search, fixed=fixed)
            counts_out[k] = info.counts
    interp = np.zeros((f, m), dtype=bool)
    interp[1:-1] = True
    boxes[0], boxes[-1] = a, b
    frame = motion_frame(_poses(poses, f))
    return InterpolationResult(boxes, interp, guess, sizes, counts_out, frame)


def _path_velocity(path: np.ndarray, pose, t: np.ndarray) -> np.ndarray:
    """(M, 2) the constant velocity of the path from a to b, in the world frame's axes (or the
    sensor's when there are no poses)."""
    a, b = path[0], path[-1]
    if pose[0] is not None:
        a, b = transform_boxes(a, pose[0]), transform_boxes(b, pose[-1])
    return (b[:, :2] - a[:, :2]) / (t[-1] - t[0])
