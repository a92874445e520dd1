"""Motion model: a constant-velocity Kalman filter per track, in the world frame when poses exist.

SAnE loaded the KITTI oxts and never used them, so the ego vehicle's own motion looked like object
motion. Here every observed box is first carried into the world frame with its frame's pose
(world_from_lidar); the filter runs there, and the prediction is carried back into the LiDAR frame
of the next frame. Without poses the filter runs in the sensor frame (ego motion then shows up as
object motion, which the filter follows as well as it can).

State: [x, y, z, yaw, l, w, h, vx, vy] (+ a yaw rate with ``TrackingParams.yaw_rate``, the
default). A track seen once starts with zero velocity and a large velocity covariance, so its first
prediction is "stays where it is in the world" with a wide uncertainty, which the guided search
turns into a wide search window. Boxes are turned about z only (``sane.boxes.transform_boxes``):
poses of a road vehicle barely roll or pitch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, transform_boxes, wrap_yaw
from sane.errors import InputError
from sane.tracking.history import Observation, full_track, track_times
from sane.tracking.params import TrackingParams

_MEASURED = 7  # x, y, z, yaw, l, w, h


def _box_to_meas(box: np.ndarray) -> np.ndarray:
    """[x, y, z, l, w, h, yaw] -> [x, y, z, yaw, l, w, h]."""
    return np.array([box[0], box[1], box[2], box[6], box[3], box[4], box[5]])


def _meas_to_box(m: np.ndarray) -> np.ndarray:
    return np.array([m[0], m[1], m[2], m[4], m[5], m[6], wrap_yaw(m[3])])


class MotionModel:
    """Kalman filter of one track. Call ``update`` with boxes in time order, then ``predict``.

    Boxes given to and returned by the model are in whatever frame the caller works in (world or
    sensor); the model itself is frame-agnostic. Positions are kept relative to the first box
    (``origin``) so large world coordinates do not cost precision.
    """

    def __init__(self, params: TrackingParams | None = None):
        self.params = params or TrackingParams()
        self.n = 10 if self.params.yaw_rate else 9
        self.x: np.ndarray | None = None  # state
        self.P: np.ndarray | None = None  # covariance
        self.time: float | None = None
        self.origin = np.zeros(3)
        self._last_yaw = 0.0  # the latest measured yaw: output yaw keeps its heading convention
        p = self.params
        self.H = np.zeros((_MEASURED, self.n))
        self.H[:, :_MEASURED] = np.eye(_MEASURED)
        self.R = np.diag(
            [p.meas_pos_std**2] * 3 + [p.meas_yaw_std**2] + [p.meas_size_std**2] * 3
        )

    # --- the filter ---------------------------------------------------------------------------
    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        p, n = self.params, self.n
        F = np.eye(n)
        F[0, 7] = F[1, 8] = dt
        Q = np.zeros((n, n))
        a2 = p.accel_std**2
        for i, v in ((0, 7), (1, 8)):  # white-noise acceleration on x/vx and y/vy
            Q[i, i] = a2 * dt**4 / 4.0
            Q[i, v] = Q[v, i] = a2 * dt**3 / 2.0
            Q[v, v] = a2 * dt**2
        Q[2, 2] = (0.2**2) * abs(dt)  # the road's height drifts slowly
        Q[4:7, 4:7] = np.eye(3) * p.size_std**2 * abs(dt)
        y2 = p.yaw_accel_std**2
        if p.yaw_rate:
            F[3, 9] = dt
            Q[3, 3] = y2 * dt**4 / 4.0
            Q[3, 9] = Q[9, 3] = y2 * dt**3 / 2.0
            Q[9, 9] = y2 * dt**2
        else:
            Q[3, 3] = y2 * abs(dt)
        return F, Q

    def initiate(self, box, time: float = 0.0) -> None:
        """Start from one box: zero velocity, large velocity covariance."""
        box = np.asarray(box, dtype=np.float64).reshape(7)
        p = self.params
        self.origin = box[:3].copy()
        self.x = np.zeros(self.n)
        self.x[:_MEASURED] = _box_to_meas(box)
        self.x[:3] -= self.origin
        diag = np.zeros(self.n)
        diag[:_MEASURED] = np.diag(self.R)
        diag[7:9] = p.init_velocity_std**2
        if p.yaw_rate:
            diag[9] = p.init_yaw_rate_std**2
        self.P = np.diag(diag)
        self.time = float(time)
        self._last_yaw = float(box[6])

    def _propagate(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        F, Q = self._transition(float(time) - self.time)
        return F @ self.x, F @ self.P @ F.T + Q

    def update(self, box, time: float, pos_std: float | None = None) -> None:
        """Advance to ``time`` and correct with an observed box (initiates a new filter).

        ``pos_std`` overrides the position measurement std of this box.
        """
        if self.x is None:
            self.initiate(box, time)
            return
        box = np.asarray(box, dtype=np.float64).reshape(7)
        x, P = self._propagate(time)
        z = _box_to_meas(box)
        z[:3] -= self.origin
        innov = z - self.H @ x
        innov[3] = wrap_yaw(innov[3])
        if abs(innov[3]) > np.pi / 2:  # a box turned by pi is the same box: heading flipped
            innov[3] = wrap_yaw(innov[3] + np.pi)
        R = self.R
        if pos_std is not None:
            R = R.copy()
            R[0, 0] = R[1, 1] = R[2, 2] = float(pos_std) ** 2
        S = self.H @ P @ self.H.T + R
        K = np.linalg.solve(S, self.H @ P).T  # P H^T S^-1 (S symmetric)
        self.x = x + K @ innov
        self.x[3] = wrap_yaw(self.x[3])
        I_KH = np.eye(self.n) - K @ self.H
        self.P = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric PSD
        self.time = float(time)
        self._last_yaw = float(box[6])

    def predict(self, time: float) -> tuple[np.ndarray, float]:
        """The box expected at ``time`` (the state is not changed) and its position std (m)."""
        if self.x is None:
            raise InputError("motion model has no observation yet")
        x, P = self._propagate(time)
        m = x[:_MEASURED].copy()
        m[:3] += self.origin
        box = _meas_to_box(m)
        # keep the heading convention of the latest box (the state may hold it flipped by pi)
        if abs(wrap_yaw(box[6] - self._last_yaw)) > np.pi / 2:
            box[6] = wrap_yaw(box[6] + np.pi)
        std = float(np.sqrt(max(P[0, 0] + P[1, 1], 0.0) / 2.0))
        return box, std

    def predict_full(self, time: float) -> tuple[np.ndarray, float, float, np.ndarray, float]:
        """``predict`` plus the yaw std (rad), the velocity (vx, vy) and its std (m/s) at ``time``."""
        box, std = self.predict(time)
        x, P = self._propagate(time)
        yaw_std = float(np.sqrt(max(P[3, 3], 0.0)))
        vel_std = float(np.sqrt(max(P[7, 7] + P[8, 8], 0.0) / 2.0))
        return box, std, yaw_std, x[7:9].copy(), vel_std

    @property
    def velocity(self) -> np.ndarray:
        """(vx, vy) in the filter's frame (m/s)."""
        return self.x[7:9].copy()


def _use_world(track: list[Observation], pose_next) -> bool:
    return pose_next is not None and all(o.pose is not None for o in track)


def fit_track(track: list[Observation], times: np.ndarray, world: bool, params: TrackingParams):
    """A MotionModel fed with the (at most ``max_history`` latest) observations of one track."""
    model = MotionModel(params)
    keep = max(int(params.max_history), 1)
    obs, times = track[-keep:], times[-keep:]
    boxes = np.array([o.box for o in obs])
    if world:
        boxes = np.vstack([transform_boxes(o.box, o.pose) for o in obs])
    for b, t, o in zip(boxes, times, obs):
        model.update(b, t, o.std)
    return model


def predict_boxes(
    prev_boxes,
    history=None,
    pose_prev=None,
    pose_next=None,
    params: TrackingParams | None = None,
    *,
    time_prev: float | None = None,
    time_next: float | None = None,
    prev_std=None,
    return_std: bool = False,
):
    """Motion-model prediction of every box of frame t in the LiDAR frame of frame t+1.

    prev_boxes: (M, 7) boxes of frame t (its LiDAR frame). history: None or, per box, its earlier
    observations (see ``sane.tracking.history``; frame t itself is appended from prev_boxes,
    pose_prev and time_prev). A track's filter runs in the world frame when pose_next and every
    one of its observations' poses are known, else in the sensor frame. The prediction time is
    ``time_next`` when every observation (and time_prev) has a time, else one period ``dt`` after
    frame t. "Next" may lie in the past (carrying backward): the history is then given in the
    order the frames were visited (times decreasing) and the filter runs backward in time.

    prev_std: position std of prev_boxes (scalar or (M,); None: annotated boxes, see
    ``Observation.std``). Returns (M, 7) boxes, and with ``return_std`` also the (M,) predicted
    position std (m).
    """
    pred = predict_tracks(prev_boxes, history, pose_prev, pose_next, params,
                          time_prev=time_prev, time_next=time_next, prev_std=prev_std)
    return (pred.boxes, pred.std) if return_std else pred.boxes


@dataclass
class Prediction:
    """What the motion model expects of every box in the next frame (its LiDAR frame)."""

    boxes: np.ndarray  # (M, 7)
    std: np.ndarray  # (M,) position std (m)
    yaw_std: np.ndarray  # (M,) yaw std (rad)
    velocity: np.ndarray  # (M, 2) velocity in the next LiDAR frame's axes (m/s, per unit of time)
    velocity_std: np.ndarray  # (M,) its std (m/s)
    world: np.ndarray  # (M,) bool: the filter ran in the world frame (ego motion removed)
    observations: np.ndarray  # (M,) observations the filter saw
    past: np.ndarray | None = None  # (M, 2) centre of an earlier observation in the next LiDAR
    # frame (world frame only, ``TrackingParams.heading_chord_frames`` back; NaN where none)


def predict_tracks(
    prev_boxes,
    history=None,
    pose_prev=None,
    pose_next=None,
    params: TrackingParams | None = None,
    *,
    time_prev: float | None = None,
    time_next: float | None = None,
    prev_std=None,
) -> Prediction:
    """``predict_boxes`` with everything the filter knows (see ``Prediction``)."""
    params = params or TrackingParams()
    prev = as_boxes(prev_boxes, name="prev_boxes")
    m = prev.shape[0]
    hist = list(history) if history is not None else [None] * m
    if len(hist) != m:
        raise InputError(f"history has {len(hist)} tracks for {m} boxes")
    pose_prev = None if pose_prev is None else np.asarray(pose_prev, dtype=np.float64)
    pose_next = None if pose_next is None else np.asarray(pose_next, dtype=np.float64)
    for name, pose in (("pose_prev", pose_prev), ("pose_next", pose_next)):
        if pose is not None and pose.shape != (4, 4):
            raise InputError(f"{name} must be 4x4, got {pose.shape}")
    try:
        pstd = np.broadcast_to(np.asarray(np.nan if prev_std is None else prev_std, float), (m,))
    except ValueError:
        raise InputError(f"prev_std must be a scalar or have {m} values") from None
    tracks = [
        full_track(hist[i], prev[i], pose_prev, time_prev, None if np.isnan(pstd[i]) else pstd[i])
        for i in range(m)
    ]
    lidar_from_world = np.linalg.inv(pose_next) if pose_next is not None else None
    out = Prediction(np.zeros((m, 7)), np.zeros(m), np.zeros(m), np.zeros((m, 2)), np.zeros(m),
                     np.zeros(m, dtype=bool), np.zeros(m, dtype=np.int64), np.full((m, 2), np.nan))
    back = max(int(params.heading_chord_frames), 1)
    for i, tr in enumerate(tracks):
        world = _use_world(tr, pose_next)
        times = track_times(tr, params.dt)
        real_times = all(o.time is not None for o in tr) and times[-1] == tr[-1].time
        if real_times and time_next is not None:
            t_next = float(time_next)
        else:  # one period on, in the direction the track was visited
            t_next = times[-1] + (params.dt if len(times) < 2 or times[-1] >= times[-2] else -params.dt)
        model = fit_track(tr, times, world, params)
        box, s, ys, vel, vs = model.predict_full(t_next)
        if world:
            box = transform_boxes(box, lidar_from_world)[0]
            vel = lidar_from_world[:2, :2] @ vel
        out.boxes[i], out.std[i], out.yaw_std[i] = box, s, ys
        out.velocity[i], out.velocity_std[i] = vel, vs
        out.world[i], out.observations[i] = world, min(len(tr), max(int(params.max_history), 1))
        if world and len(tr) >= 2:
            o = tr[-min(back, len(tr))]
            out.past[i] = transform_boxes(transform_boxes(o.box, o.pose), lidar_from_world)[0, :2]
    return out
