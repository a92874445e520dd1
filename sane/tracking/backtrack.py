"""Backtracking (the paper's Algorithm 3): overlapping boxes step back along their search paths.

Each box carries the path its greedy search took (path[0] is where it started, the prediction).
While two boxes overlap (rotated BEV footprints, ``sane.iou``), the one that has moved farther
from its start steps back one position along its own path, until they no longer overlap; then the
whole frame is checked again. Paths are first resampled at ``backtrack_step`` so a step back is a
few centimetres, not a whole recursion level.

Fixed boxes (locked by the annotator, or obstacles) never move and count as infinitely close to
their start, so the other box of a pair always gives way. A pair whose movable boxes are all back
at their start cannot be separated by backtracking and is left as it is (that overlap was already
in the prediction).
"""

from __future__ import annotations

import numpy as np

from sane.boxes import wrap_yaw
from sane.iou import bev_intersection_area_matrix
from sane.tracking.params import TrackingParams


def resample_path(path: np.ndarray, step: float) -> np.ndarray:
    """(P', 7) the polyline of path centres walked in steps of at most ``step`` metres.

    Every original node is kept; yaw is interpolated along with the centre.
    """
    path = np.asarray(path, dtype=np.float64).reshape(-1, 7)
    if path.shape[0] < 2 or step <= 0:
        return path.copy()
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        length = float(np.hypot(*(b[:2] - a[:2])))
        n = max(1, int(np.ceil(length / step - 1e-9)))
        t = (np.arange(1, n + 1) / n)[:, None]
        seg = a + t * (b - a)
        seg[:, 6] = wrap_yaw(a[6] + t[:, 0] * wrap_yaw(b[6] - a[6]))
        out.append(seg)
    return np.vstack(out)


def _overlaps(boxes: np.ndarray, tol: float) -> np.ndarray:
    area = bev_intersection_area_matrix(boxes)
    ov = area > tol
    np.fill_diagonal(ov, False)
    return ov


def backtrack(
    paths: list[np.ndarray],
    fixed=None,
    params: TrackingParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Resolve overlaps among boxes that each end at the last node of their path.

    paths: per movable box, its (P_i, 7) search path (start first). fixed: (L, 7) boxes that never
    move but block (locked boxes, obstacles). Returns the (M, 7) boxes after backtracking and the
    (M,) index of each box along its resampled path (0: back at its start).
    """
    params = params or TrackingParams()
    tol = params.overlap_area
    dense = [resample_path(p, params.backtrack_step) for p in paths]
    m = len(dense)
    fixed = np.zeros((0, 7)) if fixed is None else np.asarray(fixed, np.float64).reshape(-1, 7)
    if m == 0:
        return np.zeros((0, 7)), np.zeros(0, dtype=np.int64)
    idx = np.array([d.shape[0] - 1 for d in dense], dtype=np.int64)
    cur = np.vstack([np.array([d[i] for d, i in zip(dense, idx)]), fixed])
    starts = np.array([d[0, :2] for d in dense])

    def dist(k: int) -> float:
        if k >= m:
            return -np.inf  # fixed boxes: always the one that stays
        return float(np.hypot(*(cur[k, :2] - starts[k])))

    def step_back(k: int) -> None:
        idx[k] -= 1
        cur[k] = dense[k][idx[k]]

    while True:
        ov = _overlaps(cur, tol)
        pairs = np.argwhere(np.triu(ov, 1))
        if pairs.size == 0:
            break
        moved = False
        # pairs with the farthest-moved box first (the paper walks i, j in order; this is fairer)
        order = np.argsort([-max(dist(i), dist(j)) for i, j in pairs], kind="stable")
        for i, j in pairs[order]:
            while True:
                a = cur[[i, j]]
                if not (bev_intersection_area_matrix(a[:1], a[1:])[0, 0] > tol):
                    break
                can_i, can_j = i < m and idx[i] > 0, j < m and idx[j] > 0
                if not (can_i or can_j):
                    break  # both at their start (or fixed): backtracking cannot separate them
                k = i if can_i and (not can_j or dist(i) >= dist(j)) else j
                step_back(k)
                moved = True
        if not moved:
            break
    return cur[:m].copy(), idx
