"""What the tracker knows of a track's past: observations with their time and ego pose.

A track's history is a list of ``Observation`` (oldest first). Each observation's box is in the
LiDAR frame of *its own* frame; its ``pose`` (world_from_lidar of that frame) lets the motion model
undo the ego vehicle's motion. ``time`` is in seconds; when any time is missing, observations are
taken to be one frame period (``TrackingParams.dt``) apart. ``std`` says how much to trust the
box: annotated boxes use ``TrackingParams.meas_pos_std``; tracker proposals nobody confirmed
(fed back as history, e.g. when chaining) should carry ``TrackingParams.proposal_std``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.errors import InputError


@dataclass
class Observation:
    """One box of a track at one frame."""

    box: np.ndarray  # (7,) [x, y, z, l, w, h, yaw] in the LiDAR frame of its frame
    time: float | None = None  # seconds
    pose: np.ndarray | None = None  # (4, 4) world_from_lidar of its frame
    std: float | None = None  # position std (m); None: TrackingParams.meas_pos_std (annotated)

    def __post_init__(self):
        box = np.asarray(self.box, dtype=np.float64)
        if box.size != 7:
            raise InputError(f"observation box must have 7 values, got shape {box.shape}")
        self.box = box.reshape(7)
        if not np.all(np.isfinite(self.box)):
            raise InputError("observation box contains NaN or inf")
        if self.pose is not None:
            self.pose = np.asarray(self.pose, dtype=np.float64)
            if self.pose.shape != (4, 4):
                raise InputError(f"observation pose must be 4x4, got {self.pose.shape}")
        if self.time is not None:
            self.time = float(self.time)
        if self.std is not None:
            self.std = float(self.std)
            if not self.std > 0:
                raise InputError(f"observation std must be > 0, got {self.std}")


def as_observation(item) -> Observation:
    """Accept an Observation, a (7,) box, a dict, or a tuple (box[, time[, pose[, std]]])."""
    if isinstance(item, Observation):
        return item
    if isinstance(item, dict):
        return Observation(item["box"], item.get("time"), item.get("pose"), item.get("std"))
    if isinstance(item, tuple) and len(item) in (2, 3, 4) and np.size(item[0]) == 7:
        return Observation(*item)
    return Observation(item)


def as_track(items) -> list[Observation]:
    """Normalise one track's history: None, a (T, 7) array, or a list of observation-likes."""
    if items is None:
        return []
    if isinstance(items, np.ndarray):
        if items.size == 0:
            return []
        return [Observation(b) for b in items.reshape(-1, 7)]
    return [as_observation(it) for it in items]


def full_track(
    history_i,
    prev_box: np.ndarray,
    pose_prev: np.ndarray | None,
    time_prev: float | None,
    std: float | None = None,
) -> list[Observation]:
    """The history of one track with the frame-t box appended as its latest observation.

    If the history already ends with that box (same box, same or unknown time), it is not added
    twice: a duplicate with no time would read as a standstill.
    """
    track = as_track(history_i)
    current = Observation(prev_box, time_prev, pose_prev, std)
    if track:
        last = track[-1]
        same_time = last.time is None or time_prev is None or abs(last.time - time_prev) < 1e-9
        if same_time and np.allclose(last.box, current.box, atol=1e-9):
            track = track[:-1]
    track.append(current)
    return track


def track_times(track: list[Observation], dt: float) -> np.ndarray:
    """Times of the observations; evenly ``dt`` apart (ending at 0) when any time is missing.

    Times may increase (carrying forward) or decrease (carrying backward: the history is given
    in the order the frames were visited, so the latest visited frame is last), but strictly.
    """
    if all(o.time is not None for o in track):
        t = np.array([o.time for o in track], dtype=np.float64)
        d = np.diff(t)
        if np.all(d > 0) or (d.size and np.all(d < 0)):
            return t
    n = len(track)
    return (np.arange(n, dtype=np.float64) - (n - 1)) * dt
