"""Which end of a new box of a track is the front, from the track's other boxes.

One frame's points often cannot tell a vehicle's front from its back (a parked car seen end-on, a
sparse far one). When the object already has boxes on other frames of its track (the annotator's,
or carried ones), their direction settles it: compared in the world frame (with the frames' poses,
so the ego vehicle's turning is no object turning), a new box whose heading runs against the
track's is turned by pi. A box whose heading line differs from the track's by more than
``max_turn`` is left alone: its line may be wrong, and turning it would not fix that.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes, wrap_yaw
from sane.errors import InputError

MAX_TURN = np.pi / 4.0  # radians between the box's and the track's heading lines that still count as one line
MIN_AGREEMENT = 0.5  # length of the mean of the track's unit headings: below it, its boxes disagree


def _frame_yaw(pose) -> float:
    """The heading (radians) of a LiDAR frame's x axis in the world; 0 without a pose."""
    if pose is None:
        return 0.0
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (4, 4) or not np.all(np.isfinite(p)):
        raise InputError(f"a pose must be a finite 4x4 matrix, got shape {p.shape}")
    return float(np.arctan2(p[1, 0], p[0, 0]))


def track_front(box, track_boxes, track_poses=None, pose=None, max_turn: float = MAX_TURN):
    """(``box`` (7,) with its yaw turned by pi when it runs against the track's, whether it was
    turned). ``track_boxes`` (T, 7): the track's boxes on other frames, each in its own LiDAR
    frame; ``track_poses``: their world_from_lidar poses ((T, 4, 4), or a list with None where a
    frame has none), ``pose`` the new box's frame's; without poses every frame is the world."""
    out = np.asarray(box, dtype=np.float64).reshape(7).copy()
    boxes = as_boxes(track_boxes)
    if boxes.shape[0] == 0:
        return out, False
    poses = [None] * boxes.shape[0] if track_poses is None else list(track_poses)
    if len(poses) != boxes.shape[0]:
        raise InputError(f"{len(poses)} poses for {boxes.shape[0]} track boxes")
    world = boxes[:, 6] + np.array([_frame_yaw(p) for p in poses])
    mean = np.array([np.cos(world).mean(), np.sin(world).mean()])
    if np.hypot(*mean) < MIN_AGREEMENT:
        return out, False
    diff = wrap_yaw(out[6] + _frame_yaw(pose) - np.arctan2(mean[1], mean[0]))
    if np.cos(diff) <= -np.cos(max_turn):
        out[6] = wrap_yaw(out[6] + np.pi)
        return out, True
    return out, False
