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

Far away the road is seen only where a ring meets it: a ring at elevation e < 0 meets a flat road
at ``h / tan(-e)`` for a scanner ``h`` above it, so far out successive rings lie metres apart (11 m
at 80 m for a Pandar64's 0.17 degree rings, 1.7 m up; 14 m at 50 m for a 32-beam unit). A window
narrower than that holds no road at all beside a far car, and the car becomes the ground. So each
cell's windows are at least as wide as the gap between the road rings around it (``road_ring_gap``),
from the scanner's own ring ladder (``sane.sensor.rings``, read from the frame unless given) and
its height above the near road; beyond the last ring that meets the road, the widest window.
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
    # the windows reach the nearest road ring (see the module docstring): the scanner's ring
    # elevations (degrees; None: read from the frame's points; an empty tuple: fixed windows) and
    # its height above the road (metres; None: read from the near road)
    ring_elevations_deg: tuple[float, ...] | None = None
    sensor_height: float | None = None
    max_window_cells: int = 40  # the widest window a ring gap asks (half-width, 20 m at 0.5 m cells)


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


def road_ring_gap(r, ring_elevations_deg, sensor_height: float) -> np.ndarray:
    """Metres between the two road rings around horizontal range ``r`` (array) on a flat road
    ``sensor_height`` below the scanner; inf beyond the farthest ring that meets the road (and
    everywhere when none does)."""
    r = np.asarray(r, dtype=np.float64)
    e = np.asarray(ring_elevations_deg, dtype=np.float64).reshape(-1)
    e = np.sort(e[e < -0.05])  # rings that meet the road, steepest first
    if e.size == 0:
        return np.full(r.shape, np.inf)
    ranges = np.sort(max(float(sensor_height), 0.1) / np.tan(np.deg2rad(-e)))
    k = np.searchsorted(ranges, r)  # ranges[k - 1] <= r < ranges[k]
    nearer = np.where(k > 0, ranges[np.maximum(k - 1, 0)], 0.0)
    farther = np.where(k < ranges.size, ranges[np.minimum(k, ranges.size - 1)], np.inf)
    return farther - nearer


def near_road_height(xyz: np.ndarray, band=(4.0, 15.0)) -> float | None:
    """The scanner's height above the road from the lowest returns 4-15 m around it (the road
    beside the car), or None when too few are there."""
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    z = xyz[(r >= band[0]) & (r <= band[1]), 2]
    if z.size < 50:
        return None
    return float(-np.percentile(z, 10))


WINDOW_STEP = 2.0  # the wider windows go up by this factor: few openings, each cell within 2x of its need


def _banded_opening(low: np.ndarray, base: int, need: np.ndarray, widest: int) -> np.ndarray:
    """The opened map, each cell's window half-width at least ``base`` and its ``need`` (cells):
    openings at ``base``, twice that, ... up to ``widest``, each cell taking the first that is wide
    enough (the widest where none is)."""
    out = _opening(low, 2 * base + 1)
    half = base
    while half < widest and np.any(need > half):
        wider = min(int(np.ceil(half * WINDOW_STEP)), widest)
        out = np.where(need > half, _opening(low, 2 * wider + 1), out)
        half = wider
    return out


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
    rings = prm.ring_elevations_deg
    if rings is None:
        from sane.sensor.rings import ring_ladder  # a leaf module (numpy only): no import cycle

        ladder = ring_ladder([xyz])
        rings = () if ladder is None else tuple(float(v) for v in ladder.elevations_deg)
    height = prm.sensor_height if prm.sensor_height is not None else near_road_height(xyz)
    if len(rings):
        cx = lo[0] + c * (np.arange(nx) + 0.5)
        cy = lo[1] + c * (np.arange(ny) + 0.5)
        need = road_ring_gap(np.hypot(cx[:, None], cy[None, :]), rings, height or SENSOR_HEIGHT) / c
    else:
        need = np.zeros((nx, ny))
    with np.errstate(invalid="ignore"):
        observed = np.isfinite(low)
        for half, tol in ((prm.window_cells, prm.cell_tol), (prm.wide_window_cells, prm.wide_tol)):
            opened = _banded_opening(low, half, need, max(prm.max_window_cells, half))
            observed &= low - opened < tol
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
                       info={"cells": int(observed.sum()), "cell": c, "rings": len(rings), "sensor_height": height})
