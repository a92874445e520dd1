"""Which of two boxes fits an object's points better, with no reference box to ask.

The UI's re-fit (``G``) must never leave a box fitting its points worse than before, so the
re-fitted box and the box as it was are judged on the same evidence: the *object's points*, every
point within ``margin`` of either box (the margin the re-fit itself reads) and at least
``min_height`` above the ground. Two quantities, in this order:

1. **coverage**: how many of those points the box holds (in 3D: a top below the roof leaves the
   roof points out). Counts that differ by at most ``max(1 point, tie_share of the points)`` are a
   tie: one stray point or a scan line's jitter decides nothing.
2. **tightness**: at equal coverage the smaller box fits better, when it is at least
   ``tighter_by`` smaller in volume (less empty space around the same points).

Anything else is a tie, and a tie keeps the box as it was: the user's box is evidence too, and a
change the points do not ask for is no improvement. Measured on KITTI object + object_extra
(``scripts/refit_check.py``): see the README's benchmark table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, to_box_frame
from sane.errors import InputError

MARGIN = 0.3  # metres around either box whose points are the object's (the re-fit's own margin)
MIN_HEIGHT = 0.15  # metres above the ground a point must stand (the re-fit's half of one-click's 0.3)
TIE_SHARE = 0.01  # counts this close (as a share of the object's points, at least one point) are a tie
TIGHTER_BY = 0.1  # at equal coverage, a box this much smaller in volume fits tighter


@dataclass
class FitChoice:
    """The better of two boxes: ``box`` (7,), ``kept`` ("after" or "before"), ``reason`` (a short
    sentence a worker can read), the object's points ``total`` and how many each box holds."""

    box: np.ndarray
    kept: str
    reason: str
    total: int
    held_before: int
    held_after: int


def _near(points: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
    """Mask of the points within ``margin`` of any of the (K, 7) boxes (in each box's own axes)."""
    keep = np.zeros(points.shape[0], dtype=bool)
    for b in boxes:
        local = to_box_frame(points, b)
        keep |= np.all(np.abs(local) <= b[3:6] / 2.0 + margin, axis=1)
    return keep


def held(points: np.ndarray, box: np.ndarray) -> int:
    """How many of the (N, 3) points the (7,) box holds (its faces count as inside)."""
    if points.shape[0] == 0:
        return 0
    return int(np.all(np.abs(to_box_frame(points, box)) <= box[3:6] / 2.0, axis=1).sum())


def object_points(points, boxes, ground=None, margin: float = MARGIN, min_height: float = MIN_HEIGHT) -> np.ndarray:
    """(n, 3) points within ``margin`` of any of ``boxes`` (K, 7) and ``min_height`` above the
    ground (an object with ``height_above(points)``: a ``GroundModel``; None keeps them all)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    p = p[np.all(np.isfinite(p[:, :3]), axis=1), :3]
    p = p[_near(p, as_boxes(boxes), margin)]
    if ground is not None and p.shape[0]:
        p = p[ground.height_above(p) >= min_height]
    return p


def better_fit(points, before, after, ground=None, *, margin: float = MARGIN, min_height: float = MIN_HEIGHT,
               tie_share: float = TIE_SHARE, tighter_by: float = TIGHTER_BY) -> FitChoice:
    """The better fit of the object's points of ``before`` (the box as it was) and ``after`` (a
    re-fit of it): coverage, then tightness, a tie keeps ``before`` (see the module docstring)."""
    b0 = as_boxes(before, name="before")[0]
    b1 = as_boxes(after, name="after")[0]
    pts = object_points(points, np.vstack([b0, b1]), ground, margin, min_height)
    n = int(pts.shape[0])
    h0, h1 = held(pts, b0), held(pts, b1)

    def choice(kept: str, reason: str) -> FitChoice:
        return FitChoice((b1 if kept == "after" else b0).copy(), kept, reason, n, h0, h1)

    if np.allclose(b0, b1, atol=1e-6):
        return choice("after", "the box already fits its points")
    tie = max(1.0, tie_share * n)
    if h1 > h0 + tie:
        return choice("after", f"it holds more of the object's points ({h1} of {n}, against {h0})")
    if h1 < h0 - tie:
        return choice("before", f"the re-fit would hold fewer of the object's points ({h1} of {n}, against {h0})")
    v0, v1 = float(np.prod(b0[3:6])), float(np.prod(b1[3:6]))
    if v1 <= (1.0 - tighter_by) * v0:
        return choice("after", f"it holds about as many of the points ({h1} of {n}, against {h0}) in a tighter box")
    return choice("before", f"the re-fit holds about as many of the points ({h1} of {n}, against {h0}) "
                            "in a box no tighter")
