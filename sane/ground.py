"""Ground model of one LiDAR frame: a smooth height map z = g(x, y) built from the lowest returns.

One-click needs the ground twice: to drop ground points before region growing (the geometric
segmenter) and to put a box's bottom on the road rather than on the lowest point seen, which for a
car is a bumper or a wheel arch 20-40 cm up. A grid height map copes with slopes, crowned roads and
curbs that one global plane cannot; a RANSAC plane is kept for local use ("estimate height" on a
box when no height map exists).

Height map, in short: per cell the low-percentile z; a grey opening of that map over a window wider
than a vehicle (objects vanish from it, slopes stay) and over a wider one; cells close to both
opened surfaces are ground cells, unless a closing shows them as pits (echoes mirrored under the
road by glossy cars); every other cell is in-painted from the nearest ground cell, and the map is
lightly smoothed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from sane.errors import InputError

SENSOR_HEIGHT = 1.73  # metres, KITTI's Velodyne above the road; fallback ground z = -1.73
REACH_QUANTILE = 99.9  # the map reaches as far as this share of the returns (|x|, |y|): the scanner's reach


@dataclass
class GroundParams:
    """Height-map settings; defaults suit a roof-mounted scanner (KITTI's, nuScenes', aiMotive's)."""

    cell: float = 0.5  # metres; small enough for curbs, large enough to hold ground returns
    max_range: float | None = None  # metres (|x| or |y|); points farther away are ignored by the map. None:
    #   the scanner's reach in this frame, all but its farthest 0.1 % of returns (KITTI's HDL-64E ends at
    #   80 m, a highway Pandar64 sees the road to 150 m and more: a fixed 90 m left its far cars on a guess)
    low_quantile: float = 0.05  # per-cell z quantile: robust against a lone below-ground echo
    window_cells: int = 4  # opening half-width in cells: a 4.5 m window is wider than any vehicle
    cell_tol: float = 0.2  # a cell whose low z is this close to the opened surface is ground
    wide_window_cells: int = 10  # a 10.5 m window: reaches the road in front of a far van
    wide_tol: float = 0.35  # looser, the wide window follows bends of the terrain less well
    pit_window_cells: int = 3  # closing half-width: fills pits up to 3.5 m across (under a car)
    pit_tol: float = 0.4  # a cell this far below the closed map is a mirrored echo, not road
    smooth_cells: int = 3  # box-filter width of the final smoothing


@dataclass
class GroundModel:
    """A height map on a regular grid; ``height_at`` interpolates it bilinearly.

    Outside the grid the nearest edge value is used, so every finite (x, y) has a ground height.
    """

    origin: np.ndarray  # (2,) x, y of the centre of cell [0, 0]
    cell: float
    heights: np.ndarray  # (nx, ny) float64
    observed: np.ndarray  # (nx, ny) bool: cells with ground returns (others are in-painted)
    info: dict = field(default_factory=dict)

    @staticmethod
    def flat(z: float = -SENSOR_HEIGHT) -> GroundModel:
        """A horizontal ground at height ``z`` (a fallback for frames with no ground returns)."""
        return GroundModel(np.zeros(2), 1000.0, np.full((1, 1), float(z)), np.zeros((1, 1), bool))

    def height_at(self, xy) -> np.ndarray:
        """Ground z under each (x, y) (any leading shape, last axis >= 2)."""
        a = np.asarray(xy, dtype=np.float64)
        shape = a.shape[:-1]
        a = a.reshape(-1, a.shape[-1])[:, :2]
        nx, ny = self.heights.shape
        u = np.clip((a[:, 0] - self.origin[0]) / self.cell, 0.0, nx - 1.0)
        v = np.clip((a[:, 1] - self.origin[1]) / self.cell, 0.0, ny - 1.0)
        bad = np.isnan(u) | np.isnan(v)
        if bad.any():
            u[bad] = 0.0
            v[bad] = 0.0
        i0 = np.minimum(u.astype(np.int64), max(nx - 2, 0))  # u >= 0: truncation is floor
        j0 = np.minimum(v.astype(np.int64), max(ny - 2, 0))
        i1 = np.minimum(i0 + 1, nx - 1)
        j1 = np.minimum(j0 + 1, ny - 1)
        fu = np.minimum(u - i0, 1.0)
        fv = np.minimum(v - j0, 1.0)
        h = self.heights
        z0 = h[i0, j0] + (h[i1, j0] - h[i0, j0]) * fu
        z1 = h[i0, j1] + (h[i1, j1] - h[i0, j1]) * fu
        return (z0 + (z1 - z0) * fv).reshape(shape)

    def height_above(self, points) -> np.ndarray:
        """(N,) z of each point minus the ground under it."""
        p = np.asarray(points, dtype=np.float64)
        return p[:, 2] - self.height_at(p[:, :2])

    def ground_mask(self, points, tol: float = 0.2) -> np.ndarray:
        """(N,) True for points less than ``tol`` above the ground, or under it (echoes under the
        road cannot belong to an object standing on it)."""
        return self.height_above(points) < tol


def _closing(low: np.ndarray, size: int) -> np.ndarray:
    """Grey closing of a height map whose empty cells are +inf (they take no part)."""
    dilated = ndimage.maximum_filter(np.where(np.isfinite(low), low, -np.inf), size=size, mode="nearest")
    return ndimage.minimum_filter(np.where(np.isfinite(dilated), dilated, np.inf), size=size,
                                  mode="nearest")


def _opening(low: np.ndarray, size: int) -> np.ndarray:
    """Grey opening of a height map whose empty cells are +inf (they take no part)."""
    eroded = ndimage.minimum_filter(low, size=size, mode="nearest")
    return ndimage.maximum_filter(np.where(np.isfinite(eroded), eroded, -np.inf), size=size,
                                  mode="nearest")


def estimate_ground(points, params: GroundParams | None = None) -> GroundModel:
    """Build the height map of one frame's points ((N, >=3), LiDAR frame)."""
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    prm = params or GroundParams()
    xyz = p[:, :3].astype(np.float64)
    keep = np.all(np.isfinite(xyz), axis=1)
    reach = np.maximum(np.abs(xyz[:, 0]), np.abs(xyz[:, 1]))
    limit = prm.max_range
    if limit is None:
        limit = float(np.percentile(reach[keep], REACH_QUANTILE)) if keep.any() else 0.0
    keep &= reach <= limit
    xyz = xyz[keep]
    if xyz.shape[0] == 0:
        return GroundModel.flat()
    c = prm.cell
    lo = np.floor(xyz[:, :2].min(axis=0) / c) * c
    ij = np.floor((xyz[:, :2] - lo) / c).astype(np.int64)
    nx, ny = int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1
    flat = ij[:, 0] * ny + ij[:, 1]

    # low quantile of z per cell: sort by (cell, z), pick a rank inside each cell's run
    z = xyz[:, 2]
    frac = (z - z.min()) / (np.ptp(z) + 1.0)  # in [0, 1): one float key sorts by cell, then z
    order = np.argsort(flat + frac)
    fs, zs = flat[order], z[order]
    cells, start, count = np.unique(fs, return_index=True, return_counts=True)
    rank = np.floor(prm.low_quantile * (count - 1)).astype(np.int64)
    low = np.full(nx * ny, np.inf)
    low[cells] = zs[start + rank]
    low = low.reshape(nx, ny)

    # ground surface by grey opening (erosion then dilation): it removes every raised feature the
    # window does not fit in (cars, people, poles) yet follows slopes, and a lone low echo stays a
    # one-cell pit instead of spreading the way a plain minimum filter would spread it
    # twice: a vehicle-wide window, and a wide one for places where no road is seen between an
    # object and what stands behind it (there the small window takes a van's sill for the road)
    with np.errstate(invalid="ignore"):
        observed = np.isfinite(low)
        for half, tol in ((prm.window_cells, prm.cell_tol), (prm.wide_window_cells, prm.wide_tol)):
            observed &= low - _opening(low, 2 * half + 1) < tol
        # then pits: echoes mirrored by glossy cars and windows land under the road; a grey
        # closing of the ground cells (objects gone, so they cannot raise it) fills every pit
        # narrower than its window, and a cell far below the closed map is no ground
        ground_low = np.where(observed, low, np.inf)
        observed &= _closing(ground_low, 2 * prm.pit_window_cells + 1) - low < prm.pit_tol
    if not observed.any():
        return GroundModel.flat(float(np.percentile(xyz[:, 2], 5)))

    # in-paint non-ground cells from the nearest ground cell, then smooth with a small box filter
    heights = np.where(observed, low, 0.0)
    _, (ii, jj) = ndimage.distance_transform_edt(~observed, return_indices=True)
    heights = heights[ii, jj]
    if prm.smooth_cells > 1:
        heights = ndimage.uniform_filter(heights, size=prm.smooth_cells, mode="nearest")
    origin = lo + c / 2.0  # height_at interpolates between cell centres
    return GroundModel(origin, c, heights, observed,
                       info={"cells": int(observed.sum()), "cell": c})


def fit_plane_ransac(xyz, iterations: int = 60, tol: float = 0.08, rng=None):
    """RANSAC plane a*x + b*y + c*z + d = 0 (c > 0, unit normal) through (N, 3) points.

    Returns (plane (4,), inlier mask) or (None, empty mask) with fewer than 3 points. The best
    hypothesis is refined by least squares on its inliers.
    """
    p = np.asarray(xyz, dtype=np.float64)[:, :3]
    n = p.shape[0]
    if n < 3:
        return None, np.zeros(n, dtype=bool)
    rng = np.random.default_rng(0) if rng is None else rng
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, cc = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    normals = np.cross(b - a, cc - a)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        return None, np.zeros(n, dtype=bool)
    normals = normals[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", normals, a[ok])
    dist = np.abs(p @ normals.T + d)  # (N, K)
    score = (dist < tol).sum(axis=0)
    best = int(np.argmax(score))
    inliers = dist[:, best] < tol
    q = p[inliers]
    centroid = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - centroid, full_matrices=False)
    normal = vt[-1]
    if normal[2] < 0:
        normal = -normal
    plane = np.concatenate([normal, [-normal @ centroid]])
    inliers = np.abs(p @ plane[:3] + plane[3]) < tol
    return plane, inliers


def plane_height_at(plane, xy) -> np.ndarray:
    """z of a plane (a, b, c, d) above each (x, y)."""
    a, b, c, d = np.asarray(plane, dtype=np.float64)
    q = np.asarray(xy, dtype=np.float64)
    if abs(c) < 1e-6:
        raise InputError("a vertical plane has no height")
    return -(a * q[..., 0] + b * q[..., 1] + d) / c
