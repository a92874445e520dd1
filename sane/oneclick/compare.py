"""Which of two boxes fits an object's points better, with no reference box to ask.

The UI's re-fit (``G``) must never leave a box fitting its points worse than before, so the
re-fitted box and the box as it was are judged on what the scanner saw of the object: its points
(every point within ``margin`` of either box, at least ``min_height`` above the ground), the
empty space in front of them, and their top. In this order:

1. **coverage**, as a paired comparison: only the points one box holds and the other does not
   tell them apart. Were both boxes equally good, those points would fall to either side like a
   fair coin, so the box that holds more of them wins only by more than ``sigmas`` standard
   deviations of that coin (``sigmas * sqrt(n)`` for n such points, at least one point): a
   couple of points more on a far car, or one stray return, decides nothing. First in the
   footprint (bird's-eye view, where both fits work), then in 3D (a top below the roof).
2. **free space**: a box that reaches toward the sensor past its points by more than
   ``gap_tolerance`` beyond the other's (``sane.freespace``) claims space the beams went through.
3. **tightness**: at equal coverage and front gap, the box at least ``tighter_by`` smaller in
   volume wins (less empty space around the same points), unless it is smaller than the class's
   smallest usual member (``SizePrior.min_length`` / ``min_width``) where the other box is not: a
   far car's points show a face, not its length, and a footprint shrunk to them only cuts away the
   sides the scanner did not see.

Anything else is a tie, and a tie keeps the box as it was: the user's box is evidence too.
Measured with ``scripts/refit_check.py`` on every real folder (README, "Re-fit").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, to_box_frame
from sane.errors import InputError
from sane.freespace import front_gap
from sane.oneclick.params import SIZE_PRIORS

MARGIN = 0.3  # metres around either box whose points are the object's (the re-fit's own margin)
MIN_HEIGHT = 0.15  # metres above the ground a point must stand (the re-fit's half of one-click's 0.3)
SIGMAS = 2.0  # a coverage difference counts beyond this many standard deviations of a fair split
GAP_TOLERANCE = 0.5  # metres of front gap over the other box's that count (the tracker's tolerance)
TIGHTER_BY = 0.1  # at equal coverage, a box this much smaller in volume is tighter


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


def _inside(points: np.ndarray, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(footprint mask, 3D mask) of the (N, 3) points the (7,) box holds (faces count as inside)."""
    local = np.abs(to_box_frame(points, box))
    foot = np.all(local[:, :2] <= box[3:5] / 2.0, axis=1)
    return foot, foot & (local[:, 2] <= box[5] / 2.0)


def held(points: np.ndarray, box: np.ndarray) -> int:
    """How many of the (N, 3) points the (7,) box holds in 3D."""
    if points.shape[0] == 0:
        return 0
    return int(_inside(points, box)[1].sum())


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


def _paired(only_before: int, only_after: int, sigmas: float) -> int:
    """+1 when the after box holds clearly more of the points only one box holds, -1 when the
    before box does, 0 for a tie (see the module docstring, step 1)."""
    margin = max(1.0, sigmas * float(np.sqrt(only_before + only_after)))
    diff = only_after - only_before
    return 1 if diff > margin else -1 if -diff > margin else 0


def _below_class(box: np.ndarray, class_name: str | None) -> bool:
    """Whether the box's footprint is smaller than the class's smallest usual member (unknown
    class: never)."""
    prior = SIZE_PRIORS.get(class_name) if class_name else None
    if prior is None:
        return False
    return bool(max(box[3], box[4]) < prior.min_length or min(box[3], box[4]) < prior.min_width)


def better_fit(points, before, after, ground=None, *, class_name: str | None = None, margin: float = MARGIN,
               min_height: float = MIN_HEIGHT, sigmas: float = SIGMAS, gap_tolerance: float = GAP_TOLERANCE,
               tighter_by: float = TIGHTER_BY) -> FitChoice:
    """The better fit of the object's points of ``before`` (the box as it was) and ``after`` (a
    re-fit of it): coverage, free space in front, then tightness for an object of ``class_name``;
    a tie keeps ``before`` (see the module docstring)."""
    b0 = as_boxes(before, name="before")[0]
    b1 = as_boxes(after, name="after")[0]
    pts = object_points(points, np.vstack([b0, b1]), ground, margin, min_height)
    n = int(pts.shape[0])
    (f0, in0), (f1, in1) = _inside(pts, b0), _inside(pts, b1)
    h0, h1 = int(in0.sum()), int(in1.sum())

    def choice(kept: str, reason: str) -> FitChoice:
        return FitChoice((b1 if kept == "after" else b0).copy(), kept, reason, n, h0, h1)

    if np.allclose(b0, b1, atol=1e-6):
        return choice("after", "the box already fits its points")
    for where, m0, m1 in (("footprint", f0, f1), ("box", in0, in1)):
        verdict = _paired(int(np.sum(m0 & ~m1)), int(np.sum(m1 & ~m0)), sigmas)
        c0, c1 = int(m0.sum()), int(m1.sum())
        if verdict > 0:
            return choice("after", f"it holds more of the object's points ({c1} of {n} in its {where}, against {c0})")
        if verdict < 0:
            return choice("before", f"the re-fit would hold fewer of the object's points ({c1} of {n} in its "
                                    f"{where}, against {c0})")
    g0, g1 = front_gap(pts[f0], b0), front_gap(pts[f1], b1)
    if g0 > g1 + gap_tolerance:
        return choice("after", f"as many points, and it no longer reaches {g0:.1f} m toward the sensor past them")
    if g1 > g0 + gap_tolerance:
        return choice("before", f"the re-fit would reach {g1:.1f} m toward the sensor past the points")
    v0, v1 = float(np.prod(b0[3:6])), float(np.prod(b1[3:6]))
    if v1 <= (1.0 - tighter_by) * v0:
        if _below_class(b1, class_name) and not _below_class(b0, class_name):
            return choice("before", f"the re-fit holds about as many of the points in a box smaller than any "
                                    f"{class_name}: that only cuts the sides the scanner did not see")
        return choice("after", f"it holds about as many of the points ({h1} of {n}, against {h0}) in a tighter box")
    return choice("before", f"the re-fit holds about as many of the points ({h1} of {n}, against {h0}) "
                            "in a box no tighter")
