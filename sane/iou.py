"""Exact rotated-box overlap: bird's-eye-view IoU, 3D IoU and overlap tests, vectorised in numpy.

Why this method: each pair is solved in box A's own frame, where A is the axis-aligned rectangle
[-l/2, l/2] x [-w/2, w/2]. The intersection area is then, by Green's theorem, minus the sum over
B's four counter-clockwise edges of the integral of clamp(y, -w/2, w/2) + w/2 along dx, with x
clipped to A's extent. Every edge is handled on its own in closed form: no polygon is built, no
vertex is sorted, and no intersection point is computed twice (the usual source of trouble with
nearly parallel edges), so identical, touching, collinear, nested, degenerate and disjoint boxes
all come out right with errors of a few ulps. A bounding-circle test drops pairs that cannot
overlap before any of this, and work is done in chunks so memory stays bounded.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes
from sane.errors import InputError

# Pairs whose bounding circles overlap, evaluated at most this many at a time (memory bound).
_PAIR_CHUNK = 1 << 16
# Elements of the (rows, K) centre-distance block tested at once for the bounding-circle prune.
_PRUNE_BLOCK = 1 << 21
# Below this many pairs every pair is tested directly; above it a grid join finds candidates.
_DENSE_PAIRS = 1 << 14
# Intersections below this share of the two areas are rounding noise of touching boxes: zero.
_REL_NOISE = 1e-12

# Local corners of a unit box in the order of sane.boxes.bev_corners (counter-clockwise).
_LX = np.array([0.5, 0.5, -0.5, -0.5])
_LY = np.array([-0.5, 0.5, 0.5, -0.5])


def _pair_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) BEV intersection areas of aligned rows a[p], b[p] (validated (P, 7) boxes)."""
    ca, sa = np.cos(a[:, 6]), np.sin(a[:, 6])
    ox, oy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    cx = (ca * ox + sa * oy)[:, None]  # B's centre in A's frame
    cy = (ca * oy - sa * ox)[:, None]
    d = b[:, 6] - a[:, 6]  # exactly 0 for equal yaws, so equal boxes stay bit-exact
    cd, sd = np.cos(d)[:, None], np.sin(d)[:, None]
    lx = _LX * b[:, 3:4]
    ly = _LY * b[:, 4:5]
    xs = cx + (lx * cd - ly * sd)  # (P, 4) B's corners in A's frame
    ys = cy + (lx * sd + ly * cd)
    xe, ye = np.roll(xs, -1, axis=1), np.roll(ys, -1, axis=1)  # each edge's end corner

    hl = 0.5 * a[:, 3:4]
    hw = 0.5 * a[:, 4:5]
    height = a[:, 4:5]  # A's extent along y: the clamp's top value
    # x-extent of each edge clipped to A's
    xl = np.maximum(np.minimum(xs, xe), -hl)
    xh = np.minimum(np.maximum(xs, xe), hl)
    seg = xh - xl
    dx = xe - xs
    live = seg > 0.0  # implies dx != 0
    safe_dx = np.where(live, dx, 1.0)
    dy = ye - ys
    # y of the edge at the clipped x-ends (parameter form: well conditioned for steep edges)
    t_l = np.clip((xl - xs) / safe_dx, 0.0, 1.0)
    t_h = np.clip((xh - xs) / safe_dx, 0.0, 1.0)
    y_l = ys + t_l * dy
    y_h = ys + t_h * dy
    u = np.minimum(y_l, y_h)
    v = np.maximum(y_l, y_h)
    # mean over [u, v] of g(y) = clamp(y, -hw, hw) + hw, split below / inside / above A
    lo = np.maximum(u, -hw)
    hi = np.minimum(v, hw)
    inside = np.maximum(hi - lo, 0.0)
    above = np.maximum(v - np.maximum(u, hw), 0.0)
    span = v - u
    flat = span <= 0.0
    mean_g = np.where(
        flat,
        np.clip(u, -hw, hw) + hw,
        (inside * (0.5 * (lo + hi) + hw) + above * height) / np.where(flat, 1.0, span),
    )
    contrib = np.where(live, np.where(dx > 0.0, -seg, seg) * mean_g, 0.0)
    area = contrib.sum(axis=1)
    area_a = a[:, 3] * a[:, 4]
    area_b = b[:, 3] * b[:, 4]
    area = np.clip(area, 0.0, np.minimum(area_a, area_b))
    area[area <= _REL_NOISE * (area_a + area_b)] = 0.0
    return area


def _bounding_radius(b: np.ndarray) -> np.ndarray:
    return 0.5 * np.hypot(b[:, 3], b[:, 4])


def _candidate_blocks(a: np.ndarray, b: np.ndarray):
    """Yield (i, j) index arrays of pairs whose BEV bounding circles touch, block by block.

    Small inputs test every pair. Larger ones first join on a uniform grid whose cell is the
    largest possible reach (max radius of A + max radius of B), so only boxes in neighbouring
    cells are compared: scene-sized inputs cost about O(M + K + candidates), not O(M K).
    """
    m, k = a.shape[0], b.shape[0]
    if m == 0 or k == 0:
        return
    ra, rb = _bounding_radius(a), _bounding_radius(b)
    reach_max = float(ra.max() + rb.max())
    if not reach_max > 0.0:
        return  # only zero-size boxes: nothing can overlap
    rows = max(1, _PRUNE_BLOCK // k)
    grid = None
    if m * k > _DENSE_PAIRS:
        both = np.concatenate([a[:, :2], b[:, :2]])
        cells = float((both.max(axis=0) - both.min(axis=0)).max()) / reach_max
        if cells < 2.0**30:  # keys fit int64 comfortably; otherwise test densely
            grid = _Grid(a, b, reach_max)
            ax, ay = np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1])
            bx, by = np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1])
    for start in range(0, m, rows):
        stop = min(m, start + rows)
        if grid is None:
            ddx = a[start:stop, 0:1] - b[:, 0]
            ddy = a[start:stop, 1:2] - b[:, 1]
            reach = ra[start:stop, None] + rb
            i, j = np.nonzero(ddx * ddx + ddy * ddy <= reach * reach)
            i += start
        else:
            i, j = grid.neighbours(start, stop)
            ddx = ax.take(i) - bx.take(j)
            ddy = ay.take(i) - by.take(j)
            reach = ra.take(i) + rb.take(j)
            keep = ddx * ddx + ddy * ddy <= reach * reach
            i, j = i[keep], j[keep]
        if i.size:
            yield i, j


class _Grid:
    """B's centres bucketed in square cells of side ``cell``; finds A's 3x3 cell neighbourhoods."""

    def __init__(self, a: np.ndarray, b: np.ndarray, cell: float):
        x0 = min(a[:, 0].min(), b[:, 0].min())
        y0 = min(a[:, 1].min(), b[:, 1].min())
        ga = np.floor((a[:, :2] - (x0, y0)) / cell).astype(np.int64) + 1
        gb = np.floor((b[:, :2] - (x0, y0)) / cell).astype(np.int64) + 1
        self.ny = int(max(ga[:, 1].max(), gb[:, 1].max())) + 2  # query rows 0 .. max+1 stay apart
        key_b = gb[:, 0] * self.ny + gb[:, 1]
        self.order = np.argsort(key_b, kind="stable")
        self.keys = key_b[self.order]
        self.key_a = ga[:, 0] * self.ny + ga[:, 1]

    def neighbours(self, start: int, stop: int):
        """(i, j) of every A row in [start, stop) and every B box in its 3x3 cell block."""
        base = self.key_a[start:stop]
        # the three cells of a column (dy = -1, 0, 1) have consecutive keys: one range each
        col = np.arange(-1, 2)[:, None] * self.ny + base[None, :]
        lo = np.searchsorted(self.keys, col - 1, "left")
        hi = np.searchsorted(self.keys, col + 1, "right")
        counts = (hi - lo).ravel()
        total = int(counts.sum())
        if total == 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        rows = np.tile(np.arange(start, stop), 3)
        i = np.repeat(rows, counts)
        first = np.repeat(lo.ravel() - (np.cumsum(counts) - counts), counts)
        j = self.order[np.arange(total) + first]
        return i, j


def _pair_blocks(a: np.ndarray, b: np.ndarray):
    """Yield (i, j, intersection area) for every candidate pair, at most _PAIR_CHUNK at a time."""
    for i, j in _candidate_blocks(a, b):
        for s in range(0, i.size, _PAIR_CHUNK):
            ii, jj = i[s : s + _PAIR_CHUNK], j[s : s + _PAIR_CHUNK]
            yield ii, jj, _pair_intersection(a[ii], b[jj])


def _vertical_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Length of the z-overlap of aligned rows (broadcasts)."""
    top = np.minimum(a[..., 2] + 0.5 * a[..., 5], b[..., 2] + 0.5 * b[..., 5])
    bottom = np.maximum(a[..., 2] - 0.5 * a[..., 5], b[..., 2] - 0.5 * b[..., 5])
    return np.maximum(top - bottom, 0.0)


def _ratio(inter: np.ndarray, size_a: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """inter / union with union = a + b - inter; 0 where there is no intersection (no NaN)."""
    union = size_a + size_b - inter
    ok = (inter > 0.0) & (union > 0.0)
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=ok)
    return np.minimum(out, 1.0)


def _matrix_inputs(a, b):
    a = as_boxes(a, name="boxes A")
    b = a if b is None else as_boxes(b, name="boxes B")
    return a, b


def _one_box(box, name: str) -> np.ndarray:
    arr = as_boxes(box, name=name)
    if arr.shape[0] != 1:
        raise InputError(f"{name} must be one box of shape (7,), got {np.shape(box)}")
    return arr


def _paired_inputs(a, b):
    a = as_boxes(a, name="boxes A")
    b = as_boxes(b, name="boxes B")
    if a.shape[0] != b.shape[0]:
        raise InputError(f"paired boxes need equal counts, got {a.shape[0]} and {b.shape[0]}")
    return a, b


# --- public API ------------------------------------------------------------------------------


def bev_intersection_area_matrix(boxes_a, boxes_b=None) -> np.ndarray:
    """(M, K) bird's-eye-view intersection areas in m^2 (B defaults to A)."""
    a, b = _matrix_inputs(boxes_a, boxes_b)
    out = np.zeros((a.shape[0], b.shape[0]))
    for i, j, area in _pair_blocks(a, b):
        out[i, j] = area
    return out


def bev_iou_matrix(boxes_a, boxes_b=None) -> np.ndarray:
    """(M, K) bird's-eye-view IoU of every box of A with every box of B (B defaults to A)."""
    a, b = _matrix_inputs(boxes_a, boxes_b)
    out = np.zeros((a.shape[0], b.shape[0]))
    area_a, area_b = a[:, 3] * a[:, 4], b[:, 3] * b[:, 4]
    for i, j, inter in _pair_blocks(a, b):
        out[i, j] = _ratio(inter, area_a[i], area_b[j])
    return out


def iou_3d_matrix(boxes_a, boxes_b=None) -> np.ndarray:
    """(M, K) 3D IoU: BEV intersection x vertical overlap / union volume (B defaults to A)."""
    a, b = _matrix_inputs(boxes_a, boxes_b)
    out = np.zeros((a.shape[0], b.shape[0]))
    vol_a, vol_b = np.prod(a[:, 3:6], axis=1), np.prod(b[:, 3:6], axis=1)
    for i, j, inter in _pair_blocks(a, b):
        inter = inter * _vertical_overlap(a[i], b[j])
        out[i, j] = _ratio(inter, vol_a[i], vol_b[j])
    return out


def _paired_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    inter = np.zeros(a.shape[0])
    d = a[:, :2] - b[:, :2]
    near = np.einsum("ij,ij->i", d, d) <= (_bounding_radius(a) + _bounding_radius(b)) ** 2
    for s in range(0, a.shape[0], _PAIR_CHUNK):
        idx = np.flatnonzero(near[s : s + _PAIR_CHUNK]) + s
        inter[idx] = _pair_intersection(a[idx], b[idx])
    return inter


def bev_iou_paired(boxes_a, boxes_b) -> np.ndarray:
    """(N,) BEV IoU of row n of A with row n of B (a matched box and its reference)."""
    a, b = _paired_inputs(boxes_a, boxes_b)
    inter = _paired_intersection(a, b)
    return _ratio(inter, a[:, 3] * a[:, 4], b[:, 3] * b[:, 4])


def iou_3d_paired(boxes_a, boxes_b) -> np.ndarray:
    """(N,) 3D IoU of row n of A with row n of B."""
    a, b = _paired_inputs(boxes_a, boxes_b)
    inter = _paired_intersection(a, b) * _vertical_overlap(a, b)
    return _ratio(inter, np.prod(a[:, 3:6], axis=1), np.prod(b[:, 3:6], axis=1))


def bev_iou(box_a, box_b) -> float:
    """Bird's-eye-view IoU of two (7,) boxes."""
    a, b = _one_box(box_a, "box A"), _one_box(box_b, "box B")
    return float(bev_iou_paired(a, b)[0])


def iou_3d(box_a, box_b) -> float:
    """3D IoU of two (7,) boxes."""
    a, b = _one_box(box_a, "box A"), _one_box(box_b, "box B")
    return float(iou_3d_paired(a, b)[0])


def boxes_overlap(boxes_a, boxes_b=None, tol: float = 1e-6) -> np.ndarray:
    """(M, K) bool: the BEV footprints share more than ``tol`` m^2 (touching is not overlap).

    With B omitted, A is tested against itself and a box does not overlap itself.
    """
    same = boxes_b is None
    inter = bev_intersection_area_matrix(boxes_a, boxes_b)
    out = inter > tol
    if same:
        np.fill_diagonal(out, False)
    return out
