"""The scanner's ring spacing, read from a frame's own points.

A spinning scanner's lasers sit at fixed elevations, so on a vertical surface at range r its scan
lines lie r * (ring spacing) apart: 0.007 m per metre for KITTI's 64-beam HDL-64E (about 0.4 deg),
0.023 m per metre for nuScenes' 32-beam HDL-32E (1.33 deg). A growing radius tuned for one scanner
breaks the other's objects into rings. Each narrow azimuth column holds about one return per
ring, so the median elevation step between the column's returns (steps within one ring left out)
is the spacing; no calibration file is needed.
"""

from __future__ import annotations

import numpy as np

COLUMN_DEG = 0.1  # azimuth width of a column: under one firing step of common spinning scanners
SAME_RING_DEG = 0.15  # elevation steps below this are two returns of one ring
MIN_STEPS = 200  # fewer steps than this: no estimate (a cropped or synthetic cloud)
RANGE_BAND = (3.0, 80.0)  # metres: very near returns (the car's own body) and far stragglers left out


COLUMN_EVERY = 10  # one column in this many is read: whole columns keep every ring, and it is fast


def ring_spacing(xyz: np.ndarray) -> float:
    """Typical elevation step (radians) between adjacent scan rings, or 0.0 when the points do not
    show rings (too few, or no scanner structure)."""
    p = np.asarray(xyz)[:, :3]
    az = np.degrees(np.arctan2(p[:, 1], p[:, 0]))  # NaN rows fall out below (NaN compares False)
    col = np.floor(az / COLUMN_DEG)
    read = np.flatnonzero(np.mod(col, COLUMN_EVERY) == 0)
    q = p[read].astype(np.float64)
    rng = np.hypot(q[:, 0], q[:, 1])
    ok = (rng >= RANGE_BAND[0]) & (rng <= RANGE_BAND[1]) & np.isfinite(q[:, 2])
    if np.count_nonzero(ok) < MIN_STEPS:
        return 0.0
    col = col[read][ok].astype(np.int64)
    el = np.degrees(np.arctan2(q[ok, 2], rng[ok]))
    order = np.lexsort((el, col))
    col, el = col[order], el[order]
    steps = np.diff(el)[col[1:] == col[:-1]]
    steps = steps[steps >= SAME_RING_DEG]
    if steps.size < MIN_STEPS:
        return 0.0
    return float(np.deg2rad(np.median(steps)))
