"""Per-point features and the spherical (range-image) projection the network sees; numpy only.

The network is a range-image encoder-decoder (the LiDAR's own view: neighbours in the image are
neighbours on the sensor, and a 64 x 1024 image is cheap to convolve on two CPU cores). Each pixel
keeps its nearest point; every point then reads its pixel's output (see network.py).

Features are rotation-invariant about z (range, z, height above a local ground estimate,
intensity), so one model serves the whole 360 degrees although KITTI labels only the front camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

# Velodyne HDL-64E (KITTI): upper block of 32 beams from +2.0 to about -8.3 deg (1/3 deg apart),
# lower block of 32 from about -8.8 to -24.9 deg (1/2 deg apart). Rows follow that piecewise
# spacing so beams rarely share a row; other sensors still project, with some rows shared.
ELEVATION_KNOTS_DEG = (2.2, -8.55, -25.1)  # top edge, block boundary, bottom edge
ROWS = 64
SENSOR_HEIGHT = 1.73  # metres above the road, used where no ground is seen nearby

GROUND_CELL = 1.0  # metres: BEV cell of the local ground estimate
GROUND_WINDOW = 5  # cells: a window wider than a car, so ground beside it is seen
GROUND_EXTENT = 80.0  # metres: the estimate covers |x|, |y| up to this
COARSE_CELL = 10.0  # metres: cell of the robust reference used to reject mirror points
MIRROR_DEPTH = 0.7  # metres below that reference a return is taken for a reflection artefact
CELL_OUTLIER = 0.3  # metres below its own cell's 10 % quantile a return is taken for one too

N_FEATURES = 5  # range, z, height above ground, intensity, valid
FEATURE_NAMES = ("range", "z", "height_above_ground", "intensity", "valid")
# feature = (value - offset) / scale after clipping; stored in every model file and checked on load
NORMALISATION = {
    "range": {"scale": 30.0},
    "z": {"scale": 2.0},
    "height_above_ground": {"clip": [-1.0, 6.0], "scale": 2.0},
    "intensity": {"clip": [0.0, 1.0], "scale": 0.5, "offset": 0.25},
}


@dataclass
class Projection:
    """Where each point lands in the range image, and which point each pixel keeps."""

    rows: int
    cols: int
    row: np.ndarray  # (N,) int64
    col: np.ndarray  # (N,) int64
    pixel: np.ndarray  # (N,) int64 flat pixel index row * cols + col
    keeper: np.ndarray  # (P,) int64 index of the point each occupied pixel keeps
    keeper_pixel: np.ndarray  # (P,) int64 flat pixel index of those pixels


def _cell_index(p: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, int]:
    size = int(np.ceil(2 * GROUND_EXTENT / cell))
    ix = np.floor((p[:, 0] + GROUND_EXTENT) / cell).astype(np.int64)
    iy = np.floor((p[:, 1] + GROUND_EXTENT) / cell).astype(np.int64)
    ok = (ix >= 0) & (ix < size) & (iy >= 0) & (iy < size)
    return ix * size + iy, ok, size


def _group_quantile(keys: np.ndarray, values: np.ndarray, q: float, size: int) -> np.ndarray:
    """(size,) the q-quantile (lower rank) of values per key; NaN for empty keys."""
    out = np.full(size, np.nan, dtype=np.float32)
    if keys.size == 0:
        return out
    order = np.lexsort((values, keys))
    k = keys[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    counts = np.diff(np.r_[starts, k.size])
    pick = starts + np.floor(q * (counts - 1)).astype(np.int64)
    out[k[starts]] = values[order][pick]
    return out


def local_ground(points: np.ndarray) -> np.ndarray:
    """(N,) z of the local ground under each point: the lowest z in a 5 m x 5 m BEV window.

    Cheap and robust enough for a feature: the lowest return near an object is the road beside
    it. Returns far below their 10 m neighbourhood or their own 1 m cell (multipath "mirror"
    points under the road, seen in KITTI tracking) are ignored. Cells with no return in their window fall back to
    -SENSOR_HEIGHT.
    """
    p = np.asarray(points, dtype=np.float32)
    n = p.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.float32)
    z = p[:, 2]
    coarse, cok, csize = _cell_index(p, COARSE_CELL)
    ref = _group_quantile(coarse[cok], z[cok], 0.1, csize * csize)
    flat, ok, size = _cell_index(p, GROUND_CELL)
    ok &= cok
    zref = np.full(n, -np.inf, dtype=np.float32)
    zref[cok] = ref[coarse[cok]]
    ok &= z >= zref - MIRROR_DEPTH
    # and returns well below most of their own 1 m cell (isolated multipath points)
    fine_q = _group_quantile(flat[ok], z[ok], 0.1, size * size)
    zcell = np.full(n, -np.inf, dtype=np.float32)
    zcell[ok] = fine_q[flat[ok]]
    ok &= z >= zcell - CELL_OUTLIER
    grid = np.full(size * size, np.inf, dtype=np.float32)
    np.minimum.at(grid, flat[ok], z[ok])
    grid = ndimage.minimum_filter(grid.reshape(size, size), size=GROUND_WINDOW, mode="nearest")
    g = np.full(n, -SENSOR_HEIGHT, dtype=np.float32)
    inside = cok & (flat >= 0) & (flat < size * size)
    g[inside] = grid.reshape(-1)[flat[inside]]
    g[~np.isfinite(g)] = -SENSOR_HEIGHT
    return g


def elevation_to_row(elev_deg: np.ndarray, rows: int = ROWS) -> np.ndarray:
    """Fractional row of an elevation angle, piecewise-linear per HDL-64E block."""
    top, mid, bottom = ELEVATION_KNOTS_DEG
    half = rows / 2.0
    e = np.asarray(elev_deg, dtype=np.float64)
    upper = (top - e) / (top - mid) * half
    lower = half + (mid - e) / (mid - bottom) * half
    return np.where(e >= mid, upper, lower)


def project(points: np.ndarray, cols: int, rows: int = ROWS) -> Projection:
    """Spherical projection; each pixel keeps its nearest point (the one the sensor saw first)."""
    p = np.asarray(points, dtype=np.float32)
    x, y, z = p[:, 0].astype(np.float64), p[:, 1].astype(np.float64), p[:, 2].astype(np.float64)
    r_xy = np.hypot(x, y)
    rng = np.sqrt(r_xy**2 + z**2)
    azimuth = np.arctan2(y, x)  # 0 straight ahead, +pi/2 left
    col = np.floor((0.5 - azimuth / (2 * np.pi)) * cols).astype(np.int64) % cols
    elev = np.degrees(np.arctan2(z, r_xy))
    row = np.clip(np.floor(elevation_to_row(elev, rows)), 0, rows - 1).astype(np.int64)
    pixel = row * cols + col
    # nearest point per pixel: sort by (pixel, range) and take the first of each pixel
    order = np.lexsort((rng, pixel))
    first = np.ones(order.size, dtype=bool)
    first[1:] = pixel[order[1:]] != pixel[order[:-1]]
    keeper = order[first]
    return Projection(rows, cols, row, col, pixel, keeper, pixel[keeper])


def point_features(points: np.ndarray, ground: np.ndarray | None = None) -> np.ndarray:
    """(N, N_FEATURES) float32 normalised per-point features: range, z, height above ground,
    intensity, valid flag. Scales keep each feature roughly in [-1, 2] on KITTI."""
    p = np.asarray(points, dtype=np.float32)
    if ground is None:
        ground = local_ground(p)
    rng = np.sqrt((p[:, :3].astype(np.float64) ** 2).sum(axis=1)).astype(np.float32)
    f = np.empty((p.shape[0], N_FEATURES), dtype=np.float32)
    nz = NORMALISATION
    f[:, 0] = rng / nz["range"]["scale"]
    f[:, 1] = p[:, 2] / nz["z"]["scale"]
    f[:, 2] = np.clip(p[:, 2] - ground, *nz["height_above_ground"]["clip"]) / nz["height_above_ground"]["scale"]
    inten = p[:, 3] if p.shape[1] > 3 else np.zeros(p.shape[0], np.float32)
    if inten.size and float(inten.max()) > 1.5:  # a 0-255 sensor (nuScenes) not yet rescaled
        inten = inten / 255.0
    ni = nz["intensity"]
    f[:, 3] = (np.clip(inten, *ni["clip"]) - ni["offset"]) / ni["scale"]
    f[:, 4] = 1.0
    return f


def range_image(features: np.ndarray, proj: Projection) -> np.ndarray:
    """(C, rows, cols) float32 image of the keepers' features; empty pixels are all zero."""
    c = features.shape[1]
    img = np.zeros((proj.rows * proj.cols, c), dtype=np.float32)
    img[proj.keeper_pixel] = features[proj.keeper]
    return np.ascontiguousarray(img.T.reshape(c, proj.rows, proj.cols))
