"""The frame a track's boxes are related in across frames: the world, or the sensor.

With an ego pose (world_from_lidar) on every frame involved, the tracker, the carry, the
interpolation and a track's front compare boxes in the world frame, so the ego vehicle's own motion
is not object motion. One pose missing and the whole computation runs in the sensor frame instead:
a box is read as if the sensor had not moved (a constant velocity there is still a model; the ego's
own motion then shows as the objects' motion). Mixing the two would be wrong either way, so
"no pose" is never read as the identity next to frames that have one.

``motion_frame`` is the one rule every caller uses, and what their answers report.
"""

from __future__ import annotations

import numpy as np

from sane.errors import InputError

WORLD = "world"
SENSOR = "sensor"
FRAMES = (WORLD, SENSOR)


def has_pose(pose) -> bool:
    """True for a world_from_lidar matrix, False for None; InputError for anything else (a pose
    that is there but broken is bad input, not a missing pose)."""
    if pose is None:
        return False
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (4, 4) or not np.all(np.isfinite(p)):
        raise InputError(f"a pose must be a finite 4x4 matrix, got shape {p.shape}")
    return True


def motion_frame(poses) -> str:
    """``WORLD`` when every pose of ``poses`` (an iterable; None where a frame has none) is given
    and there is at least one, else ``SENSOR``."""
    poses = list(poses)
    return WORLD if poses and all(has_pose(p) for p in poses) else SENSOR
