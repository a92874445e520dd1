"""Which end of a new box of a track is the front, from the track's other boxes.

One frame's points often cannot tell a vehicle's front from its back (a parked car seen end-on, a
sparse far one). When the object already has boxes on other frames of its track (the annotator's,
or carried ones), their direction settles it: compared in the world frame (with the frames' poses,
so the ego vehicle's turning is no object turning; in the sensor frame when any of the frames has
no pose, ``sane.tracking.egoframe``), a new box whose heading runs against the
track's is turned by pi. A box whose heading line differs from the track's by more than
``max_turn`` is left alone: its line may be wrong, and turning it would not fix that.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes, wrap_yaw
from sane.errors import InputError
from sane.tracking.egoframe import WORLD, has_pose, motion_frame

MAX_TURN = np.pi / 4.0  # radians between the box's and the track's heading lines that still count as one line
MIN_AGREEMENT = 0.5  # length of the mean of the track's unit headings: below it, its boxes disagree


def _frame_yaw(pose, world: bool) -> float:
    """The heading (radians) of a LiDAR frame's x axis in the world; 0 in the sensor frame."""
    if not world or not has_pose(pose):
        return 0.0
    p = np.asarray(pose, dtype=np.float64)
    return float(np.arctan2(p[1, 0], p[0, 0]))


def track_front(box, track_boxes, track_poses=None, pose=None, max_turn: float = MAX_TURN):
    """(``box`` (7,) with its yaw turned by pi when it runs against the track's, whether it was
    turned). ``track_boxes`` (T, 7): the track's boxes on other frames, each in its own LiDAR
    frame; ``track_poses``: their world_from_lidar poses ((T, 4, 4), or a list with None where a
    frame has none), ``pose`` the new box's frame's; one of them missing (or none given) and the
    headings are compared in the sensor frame (``sane.tracking.egoframe.motion_frame``)."""
    out = np.asarray(box, dtype=np.float64).reshape(7).copy()
    boxes = as_boxes(track_boxes)
    if boxes.shape[0] == 0:
        return out, False
    poses = [None] * boxes.shape[0] if track_poses is None else list(track_poses)
    if len(poses) != boxes.shape[0]:
        raise InputError(f"{len(poses)} poses for {boxes.shape[0]} track boxes")
    world = motion_frame([*poses, pose]) == WORLD
    heading = boxes[:, 6] + np.array([_frame_yaw(p, world) for p in poses])
    mean = np.array([np.cos(heading).mean(), np.sin(heading).mean()])
    if np.hypot(*mean) < MIN_AGREEMENT:
        return out, False
    diff = wrap_yaw(out[6] + _frame_yaw(pose, world) - np.arctan2(mean[1], mean[0]))
    if np.cos(diff) <= -np.cos(max_turn):
        out[6] = wrap_yaw(out[6] + np.pi)
        return out, True
    return out, False
