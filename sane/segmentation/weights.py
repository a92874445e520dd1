"""Algorithm 1 of the SAnE paper: the denoising weight penalty, exact and vectorised.

For each labelled object, in order::

    I_in  = points inside the box
    box.dimensions += nO              # the paper adds nO to l, w and h: nO / 2 on every side
    I_out = points inside the enlarged box
    W[I_out] = nW                     # noise weight: the shell around the object and its bottom
    zMin = min(z[I_in]) + zO
    W[I_in and z > zMin] = w          # normal weight: the object proper, above its ground contact

Points no object touches keep ``default``. A later object overwrites an earlier one where they
overlap, as the paper's loop does; the vectorised form reproduces that by taking, for each point,
the last object that touches it. An object with no point inside sets only its shell to ``nW``.

Chosen values (``DEFAULT_PARAMS``; the paper publishes none): ``nO = 0.6`` m, i.e. 0.3 m on every
side -- the band where kerbs, hedges, walls and the road touch an object in KITTI, and wider than
KITTI's box slack of 0.1-0.2 m, so the penalty lands on real neighbours rather than on the object's
own points left outside a loose box. ``nW = 4``: an error in that band costs four background
errors, enough to sharpen the boundary while the far background (~90 % of the camera's points)
still drives most of the loss. ``w = 2``: object points are only ~3-5 % of the camera's points;
doubling them offsets part of that imbalance yet stays below ``nW`` so the boundary dominates.
``zO = 0.2`` m: the lowest 20 cm of an object (tyres on asphalt, feet) is where object and ground
mix; those points keep ``nW`` (their target is background when they lie on the ground, see
targets.py), which is what lets one-click work without a ground-removal step.
Measured (held out: trained on KITTI object + 100 synthetic frames, 1000 steps, scored on KITTI
tracking; foreground IoU at the plain argmax / at the best background threshold): these values
0.576 / 0.665; a stronger setting (nO 1.0, nW 8, w 2, zO 0.3) 0.483 / 0.644, so the milder one
was kept. Plain cross-entropy trained the same way scored 0.711 / 0.720: between runs the spread
is about 0.1, so on 10 training frames the weighting shows no reliable gain (see README).
"""

from __future__ import annotations

import numpy as np

from sane.boxes import enlarge_boxes, points_in_boxes
from sane.errors import InputError

# noise offset (m, added to each dimension), noise weight, normal weight, ground offset (m)
DEFAULT_PARAMS = {"nO": 0.6, "nW": 4.0, "w": 2.0, "zO": 0.2}


def denoise_weights(
    points: np.ndarray,
    boxes: np.ndarray,
    nO: float = DEFAULT_PARAMS["nO"],
    nW: float = DEFAULT_PARAMS["nW"],
    w: float = DEFAULT_PARAMS["w"],
    zO: float = DEFAULT_PARAMS["zO"],
    default: float = 1.0,
) -> np.ndarray:
    """(N,) float32 per-point loss weights of Algorithm 1 for the (M, 7) boxes of one frame."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {pts.shape}")
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    n = pts.shape[0]
    out = np.full(n, default, dtype=np.float32)
    if n == 0 or b.shape[0] == 0:
        return out
    xyz = pts[:, :3].astype(np.float64)
    z = xyz[:, 2]
    inside = points_in_boxes(xyz, b)  # (N, M): I_in per object
    # line 4: dimensions + nO. enlarge_boxes grows by a margin on every side, so margin = nO / 2.
    shell = points_in_boxes(xyz, enlarge_boxes(b, float(nO) / 2.0))  # (N, M): I_out per object
    # line 7: zMin per object (+inf for an empty box, so line 8 selects nothing there)
    z_min = np.where(inside, z[:, None], np.inf).min(axis=0) + float(zO)
    high = inside & (z[:, None] > z_min[None, :])  # line 8's selection
    touched = high | shell
    any_touch = touched.any(axis=1)
    m = b.shape[0]
    last = m - 1 - np.argmax(touched[:, ::-1], axis=1)  # the last object in loop order wins
    value = np.where(high[np.arange(n), last], np.float32(w), np.float32(nW))
    out[any_touch] = value[any_touch]
    return out
