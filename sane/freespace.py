"""The space a scanner saw to be empty in front of an object: a box's *front gap*.

The beams that met an object's visible face passed through the space between the sensor and that
face, so a box that reaches toward the sensor past its points claims space that was seen empty.
The front gap is how far, at the least, a box goes on in front of its points along their lines of
sight (the sensor at the origin): 0 when the nearest face lies on the box's edge. The guided
search (``sane.tracking.search``) and the re-fit's judgement (``sane.oneclick.compare``) both use
it; what the far sides hold the scanner did not see, so nothing like it exists for them.
"""

from __future__ import annotations

import numpy as np


def front_gaps(qx, qy, hl: float, hw: float, c: float, s: float, pts: np.ndarray, inside) -> np.ndarray:
    """(T,) the front gap of T candidate boxes of one size and heading (half-length ``hl``,
    half-width ``hw``, heading cos ``c`` / sin ``s``) at once: ``qx``/``qy`` (T, N) are the points'
    coordinates along and across each candidate, ``inside`` (T, N) which of the (N, >=2) ``pts``
    each holds. Infinite for a candidate that holds none."""
    rng = np.maximum(np.hypot(pts[:, 0], pts[:, 1]), 1e-6)
    ux, uy = -pts[:, 0] / rng, -pts[:, 1] / rng  # toward the sensor, in x, y
    dl, dw = ux * c + uy * s, -ux * s + uy * c  # ... in the box's axes
    with np.errstate(divide="ignore", invalid="ignore"):
        tl = np.where(np.abs(dl) > 1e-9, (np.sign(dl) * hl - qx) / dl, np.inf)
        tw = np.where(np.abs(dw) > 1e-9, (np.sign(dw) * hw - qy) / dw, np.inf)
    t = np.minimum(tl, tw)
    return np.where(inside, t, np.inf).min(axis=1, initial=np.inf)


def front_gap(points: np.ndarray, box: np.ndarray) -> float:
    """The front gap of one (7,) box over the (N, >=2) points its footprint holds (inf: none)."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape[0] == 0:
        return float("inf")
    c, s = np.cos(box[6]), np.sin(box[6])
    dx, dy = p[:, 0] - box[0], p[:, 1] - box[1]
    qx, qy = dx * c + dy * s, -dx * s + dy * c
    hl, hw = box[3] / 2.0, box[4] / 2.0
    inside = (np.abs(qx) <= hl) & (np.abs(qy) <= hw)
    return float(front_gaps(qx[None], qy[None], hl, hw, c, s, p, inside[None])[0])
