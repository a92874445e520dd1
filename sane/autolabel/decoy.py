"""A decoy pre-label for a gold frame: a car-sized box on bare ground, where no object is.

A worker who checks the pre-labels rejects it (one action a task); one who accepts everything keeps
it, and on the gold frame it matches no reference box, so QA sees the pre-labels were not checked
(``sane.qa.prelabels``: ``unchecked_errors``). The spot is read off the frame's own points, so it
holds for any scanner: a footprint, with a margin, that has ground returns around it and no return
above the ground in it. Deterministic for the frame's points and ``seed`` (every worker of a task,
and every reload, sees the same decoy).
"""

from __future__ import annotations

import numpy as np

from sane.oneclick.params import SIZE_PRIORS

DECOY_CLASS = "Car"
RANGES = (9.0, 12.0, 15.0, 18.0, 21.0)  # m from the sensor: near enough to be plainly empty
DIRECTIONS = 24
NEIGHBOURHOOD = 4.0  # m around the spot read for its ground
MIN_GROUND_POINTS = 15  # returns around the spot: the scanner sees the ground there
ABOVE_GROUND = 0.25  # m: a return higher than this over the ground is something standing
MARGIN = 0.6  # m around the footprint kept free


def decoy_box(points, seed: int = 0) -> np.ndarray | None:
    """(7,) the decoy's box in the frame's LiDAR frame, or None where the frame has no free spot."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        return None
    xyz = pts[:, :3]
    prior = SIZE_PRIORS[DECOY_CLASS]
    length, width, height = prior.length, prior.width, prior.height
    rng = np.random.default_rng([int(seed) & 0x7FFFFFFF, 29])
    spots = [(r, a) for r in RANGES for a in rng.permutation(DIRECTIONS) * (2 * np.pi / DIRECTIONS)]
    for r, a in spots:
        cx, cy = r * np.cos(a), r * np.sin(a)
        near = xyz[np.hypot(xyz[:, 0] - cx, xyz[:, 1] - cy) < NEIGHBOURHOOD]
        if near.shape[0] < MIN_GROUND_POINTS:
            continue
        ground = float(np.percentile(near[:, 2], 20))
        yaw = a + np.pi / 2  # along the circle: as a car parked beside a road round the sensor would
        c, s = np.cos(yaw), np.sin(yaw)
        dx, dy = near[:, 0] - cx, near[:, 1] - cy
        along, across = c * dx + s * dy, -s * dx + c * dy
        inside = (np.abs(along) <= length / 2 + MARGIN) & (np.abs(across) <= width / 2 + MARGIN)
        if np.any(near[inside, 2] > ground + ABOVE_GROUND):
            continue
        return np.array([cx, cy, ground + height / 2, length, width, height, float(np.arctan2(s, c))])
    return None
