"""One frame's points prepared for many small square crops (one or more per tracked box).

A KITTI sweep has ~120k points; masking all of them for every box and every search pass cost more
than the search itself. Columns are copied once into contiguous arrays (strided column access is
several times slower), and when a frame has many boxes a bird's-eye-view bucket grid is built with
a radix sort of cell keys, after which a crop reads only the cells it covers.
"""

from __future__ import annotations

import numpy as np

_MAX_CELLS = 65535  # keys fit uint16: numpy's stable argsort is then a radix sort
GRID_MIN_BOXES = 4  # below this many boxes per frame, building the grid costs more than it saves


class PointGrid:
    """Points (N, >=3) ready for ``crop``; ``use_grid`` adds the bucket grid."""

    def __init__(self, xyz: np.ndarray, use_grid: bool = True, cell: float = 2.0):
        pts = np.asarray(xyz)
        self.xyz = pts[:, :3]
        self.n = pts.shape[0]
        self.x = np.ascontiguousarray(pts[:, 0])
        self.order = None
        if not use_grid or self.n == 0:
            return
        y = np.ascontiguousarray(pts[:, 1])
        lo = np.array([self.x.min(), y.min()], dtype=np.float64)
        span = np.maximum(np.array([self.x.max(), y.max()], dtype=np.float64) - lo, 1e-6)
        while np.prod(np.floor(span / cell) + 1) > _MAX_CELLS:  # grow cells to fit the key type
            cell *= 1.5
        self.cell, self.origin = float(cell), lo
        self.nx, self.ny = (int(v) for v in np.floor(span / cell) + 1)
        ix = np.clip(((self.x - lo[0]) / cell).astype(np.int32), 0, self.nx - 1)
        iy = np.clip(((y - lo[1]) / cell).astype(np.int32), 0, self.ny - 1)
        key = (ix * self.ny + iy).astype(np.uint16)
        self.order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=self.nx * self.ny)
        self.starts = np.concatenate([[0], np.cumsum(counts)])

    def _candidates(self, cx: float, cy: float, half: float) -> np.ndarray:
        """Indices of the points in the cells that the square touches (a superset)."""
        def cell(v, o, n):
            return int(np.clip(np.floor((v - o) / self.cell), 0, n - 1))

        ox, oy = self.origin
        ix0, ix1 = cell(cx - half, ox, self.nx), cell(cx + half, ox, self.nx)
        iy0, iy1 = cell(cy - half, oy, self.ny), cell(cy + half, oy, self.ny)
        rows = np.arange(ix0, ix1 + 1) * self.ny
        a, b = self.starts[rows + iy0], self.starts[rows + iy1 + 1]
        parts = [self.order[s:e] for s, e in zip(a, b) if e > s]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def crop(self, centre, half: float, zmin: float = -np.inf, zmax: float = np.inf) -> np.ndarray:
        """float64 (K, 3) points with |x - cx| <= half, |y - cy| <= half, zmin <= z <= zmax."""
        if self.n == 0:
            return np.zeros((0, 3))
        cx, cy = float(centre[0]), float(centre[1])
        if self.order is not None:
            idx = self._candidates(cx, cy, half)
        else:
            idx = np.flatnonzero((self.x >= cx - half) & (self.x <= cx + half))
        pts = self.xyz[idx]
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        m = (np.abs(x - cx) <= half) & (np.abs(y - cy) <= half) & (z >= zmin) & (z <= zmax)
        return pts[m].astype(np.float64)
