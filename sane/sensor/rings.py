"""A spinning scanner's rings, read from its points: the spacing, the beam count and the ladder.

A spinning scanner's lasers sit at fixed elevations, so on a vertical surface at range r its scan
lines lie r * (ring spacing) apart: 0.007 m per metre for KITTI's 64-beam HDL-64E (about 0.4 deg),
0.023 m per metre for nuScenes' 32-beam HDL-32E (1.33 deg). A narrow azimuth column holds about
one return per ring, so the elevation steps between a column's returns (steps within one ring left
out) are the ring steps; no calibration file is needed.

How narrow: a column must be at least one firing step wide or it misses rings (a Pandar64 fires its
lasers staggered over 0.2 deg, a 0.1 deg column holds every other ring and reads twice its 0.167
deg), and not much wider, or one ring's returns at two ranges (the lasers sit a few centimetres off
the origin, so a ring's elevation seen from the origin changes with range) read as two rings. The
column is the narrowest of a doubling series whose median ring count the next one no longer raises.

The ladder: in the columns that hold every ring (walls and vehicles beside the car), the k-th
return from the bottom is ring k; per ring the median over such columns is its elevation. Seen from
the origin a ring's elevation is e + dz / d (dz: its laser's height off the origin, d: range), so
where a ring's returns spread in range, e is the intercept of a line fit in 1 / d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WIDTHS_DEG = (0.1, 0.2, 0.4, 0.8, 1.6)  # candidate column widths: a doubling series
SATURATED = 1.15  # the next width raises the median ring count by less than this factor: wide enough
SAME_RING_DEG = 0.06  # elevation steps below this are two returns of one ring (finest common: 0.1 deg)
MIN_STEPS = 200  # fewer steps than this: no estimate (a cropped or synthetic cloud)
RANGE_BAND = (2.0, 150.0)  # metres: the car's own body and far stragglers left out
COLUMN_EVERY = 10  # ring_spacing reads one column in this many, at every width: whole columns keep every ring
TOP_COUNTS = 90.0  # the beam count is read among the columns with about this percentile of rings or more
CLIFF_SHARE = 0.2  # ... as the most rings that this share of the most common of those counts still holds
MIN_FULL_COLUMNS = 10  # columns that show every ring needed for a ladder
SPREAD_FOR_FIT = 1.5  # a ring's ranges must spread by this factor (p90 / p10) to fit e + dz / d


@dataclass
class ColumnRings:
    """The rings seen in each azimuth column: per column its ring count, per ring (bottom first
    within each column) its mean elevation (deg) and mean horizontal range (m)."""

    width_deg: float
    counts: np.ndarray  # (C,) rings per column
    elevation: np.ndarray  # (R,) deg, the columns' rings one after the other
    range: np.ndarray  # (R,) m
    column: np.ndarray  # (C,) each column's index: its azimuth is column * width_deg

    def steps(self) -> np.ndarray:
        """Elevation steps (deg) between adjacent rings of one column."""
        if self.counts.size == 0:
            return np.zeros(0)
        col = np.repeat(np.arange(self.counts.size), self.counts)
        return np.diff(self.elevation)[col[1:] == col[:-1]]


def _polar(xyz: np.ndarray):
    """(azimuth deg, elevation deg, horizontal range) of the finite points in the range band."""
    p = np.asarray(xyz)[:, :3].astype(np.float64)
    rng = np.hypot(p[:, 0], p[:, 1])
    ok = (rng >= RANGE_BAND[0]) & (rng <= RANGE_BAND[1]) & np.isfinite(p[:, 2])  # NaN compares False
    p, rng = p[ok], rng[ok]
    return np.degrees(np.arctan2(p[:, 1], p[:, 0])), np.degrees(np.arctan2(p[:, 2], rng)), rng


def column_rings(az: np.ndarray, el: np.ndarray, rng: np.ndarray, width_deg: float,
                 same_ring_deg: float = SAME_RING_DEG, every: int = 1) -> ColumnRings:
    """Group the returns of each ``width_deg`` azimuth column (one in ``every``) into rings.
    ``az`` may carry an offset of k * 1000 deg per frame, so several frames' columns stay apart."""
    col = np.floor(az / width_deg).astype(np.int64)
    if every > 1:
        read = np.mod(col, every) == 0
        col, el, rng = col[read], el[read], rng[read]
    if col.size == 0:
        return ColumnRings(width_deg, np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int64))
    order = np.lexsort((el, col))
    col, el, rng = col[order], el[order], rng[order]
    same_col = col[1:] == col[:-1]
    new_ring = np.r_[True, ~same_col | (np.diff(el) >= same_ring_deg)]
    ring = np.cumsum(new_ring) - 1
    n = np.bincount(ring)
    column = np.cumsum(np.r_[True, ~same_col]) - 1
    counts = np.bincount(column[new_ring])
    return ColumnRings(width_deg, counts, np.bincount(ring, weights=el) / n, np.bincount(ring, weights=rng) / n,
                       col[np.r_[True, ~same_col]])


def saturated_rings(az: np.ndarray, el: np.ndarray, rng: np.ndarray, sample: bool = False) -> ColumnRings | None:
    """The rings per column at the narrowest width of ``WIDTHS_DEG`` that holds every ring the
    scanner fires there (the next width no longer raises the median count); ``sample``: read only
    one column in ``COLUMN_EVERY`` (fast, for a per-frame estimate)."""
    prev, prev_median = None, 0.0
    for w in WIDTHS_DEG:
        rings = column_rings(az, el, rng, w, every=COLUMN_EVERY if sample else 1)
        median = float(np.median(rings.counts)) if rings.counts.size else 0.0
        if prev is not None and median <= SATURATED * prev_median:
            return prev
        prev, prev_median = rings, median
    return prev


def ring_spacing(xyz: np.ndarray) -> float:
    """Typical elevation step (radians) between adjacent scan rings, or 0.0 when the points do not
    show rings (too few, or no scanner structure)."""
    az, el, rng = _polar(xyz)
    if az.size < MIN_STEPS:
        return 0.0
    rings = saturated_rings(az, el, rng, sample=True)
    steps = rings.steps() if rings is not None else np.zeros(0)
    if steps.size < MIN_STEPS:
        return 0.0
    return float(np.deg2rad(np.median(steps)))


@dataclass
class RingLadder:
    """The scanner's rings as measured: ``beams`` rings at ``elevations_deg`` (bottom first)."""

    beams: int
    elevations_deg: np.ndarray  # (beams,) ascending
    column_deg: float  # the column width the rings were read at
    full_columns: int  # columns that showed every ring (the ladder's support)
    top_deg: float  # the top and bottom rings' elevations, corrected for parallax where possible:
    bottom_deg: float  # the vertical field of view

    @property
    def steps_deg(self) -> np.ndarray:
        return np.diff(self.elevations_deg)


def _ring_elevation(el: np.ndarray, rng: np.ndarray) -> float:
    """A ring's elevation (deg) from its returns in the full columns: the intercept of
    el = e + dz / d where the ranges spread enough to separate the two, else the median."""
    lo, hi = np.percentile(rng, [10, 90])
    if el.size >= MIN_FULL_COLUMNS and hi >= SPREAD_FOR_FIT * lo:
        x = 1.0 / rng
        coef = np.polyfit(x, np.deg2rad(el), 1)
        return float(np.rad2deg(coef[1]))
    return float(np.median(el))


def ring_ladder(frames_xyz) -> RingLadder | None:
    """The ring ladder of a scanner from one or more of its frames ((N, >=3) each, sensor at the
    origin), or None when the points show no ring structure."""
    parts = [_polar(np.asarray(x)) for x in frames_xyz]
    parts = [p for p in parts if p[0].size]
    if not parts or sum(p[0].size for p in parts) < MIN_STEPS:
        return None
    az = np.concatenate([p[0] + 1000.0 * i for i, p in enumerate(parts)])  # frames' columns apart
    el = np.concatenate([p[1] for p in parts])
    rng = np.concatenate([p[2] for p in parts])
    first = saturated_rings(az, el, rng)
    steps = first.steps() if first is not None else np.zeros(0)
    if steps.size < MIN_STEPS:
        return None
    # a ring's returns split by parallax must not count twice: a third of the typical step apart
    # is still one ring (the finest common spacing is far above the first pass's threshold)
    same = max(SAME_RING_DEG, float(np.percentile(steps, 10)) / 3.0)
    # the saturated width, or twice it where more columns show every ring there: a return lost
    # here and there (a dark surface) empties a ring of a one-return column, not of a two-return one
    best = None
    for width in (first.width_deg, 2.0 * first.width_deg):
        rings = column_rings(az, el, rng, width, same_ring_deg=same)
        beams = beam_count(rings.counts)
        full = np.flatnonzero(rings.counts == beams)
        if best is None or full.size > best[2].size:
            best = (rings, beams, full, width)
    rings, beams, full, width = best
    if beams < 2 or full.size < MIN_FULL_COLUMNS:
        return None
    starts = np.r_[0, np.cumsum(rings.counts)[:-1]]
    idx = starts[full][:, None] + np.arange(beams)[None, :]
    E, R = rings.elevation[idx], rings.range[idx]
    return RingLadder(beams, np.median(E, axis=0), width, int(full.size),
                      top_deg=_ring_elevation(E[:, -1], R[:, -1]), bottom_deg=_ring_elevation(E[:, 0], R[:, 0]))


def beam_count(counts: np.ndarray) -> int:
    """The beam count from the rings per column: many columns show every ring (a wall, a car
    beside the sensor), a few one more (a ring split at an edge, two ranges in one column), so the
    count is where the top of the histogram falls off a cliff, not its maximum."""
    c = np.asarray(counts, dtype=np.int64)
    if c.size == 0:
        return 0
    floor = int(np.percentile(c, TOP_COUNTS)) - 2
    values, n = np.unique(c[c >= floor], return_counts=True)
    return int(values[n >= CLIFF_SHARE * n.max()].max())


def ring_pattern(steps_deg: np.ndarray) -> str:
    """``uniform`` (every step within 25 % of the median: an HDL-32E), ``blocks`` (a few runs of
    regular steps: the HDL-64E's two blocks, a Pandar64's dense middle), or ``irregular``: many
    steps squeezed below half of both neighbours, as when two scanners' rings interleave."""
    s = np.asarray(steps_deg, dtype=np.float64)
    if s.size < 3:
        return "unknown"
    med = float(np.median(s))
    if np.all(np.abs(s - med) <= 0.25 * med):
        return "uniform"
    squeezed = (s[1:-1] < 0.5 * s[:-2]) & (s[1:-1] < 0.5 * s[2:])
    if int(squeezed.sum()) >= max(3, int(0.1 * s.size)):
        return "irregular"
    return "blocks"
