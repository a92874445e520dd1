"""A scene's sensor profile: what the assists assume about the scanner, measured from its frames.

Ring spacing, beam count and vertical field of view (``rings``), the mounting height above the
road, the range of the returns, the horizontal field of view, the intensity scale and the points
per frame, read from a few frames of a scene (the sensor at the origin, the DESIGN's LiDAR frame).
It is measured at import, stored with the scene, shown on its admin page, and handed to every
assist, so no assist needs a constant that fits one scanner (KITTI's HDL-64E) only.

Mounting height: the road under the car. Per 1 m cell of the ring 2.5-10 m around the sensor the
low decile of z is the road there (a car beside it lifts its cells, a kerb a few), a RANSAC plane
through those cells is the road, and its height under the origin is minus the mounting height; its
tilt against the sensor's z axis is kept too (a sensor mounted tilted, or a sloped road).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from sane.errors import InputError
from sane.planes import fit_plane_ransac, plane_height_at
from sane.sensor.rings import ring_ladder, ring_pattern, ring_spacing

PROFILE_VERSION = 1
MEASURED_FRAMES = 5  # frames read, spread over the scene: a ladder needs columns that see every ring
GROUND_BAND = (2.5, 10.0)  # metres around the sensor whose low returns are the road under the car
GROUND_CELL = 1.0  # metres
GROUND_LOW = 0.1  # the cell's low decile: a stray echo under the road does not set it
GROUND_MIN_CELLS = 20
AZIMUTH_BIN_DEG = 1.0  # horizontal field of view: the 1 deg bins of azimuth that hold returns
FULL_TURN_DEG = 350.0  # this much coverage or more is a full turn (a mast or the car's roof shades a few)


@dataclass(frozen=True)
class SensorProfile:
    """What a scene's frames show about its scanner. Angles in degrees, lengths in metres; None (or
    0 for counts) where the frames did not show it. ``to_dict``/``from_dict`` give plain JSON."""

    version: int = PROFILE_VERSION
    frames: int = 0  # frames measured
    points_per_frame: int = 0  # median over those frames
    points_min: int = 0
    points_max: int = 0
    beams: int = 0  # rings seen in the columns that show every ring
    ring_elevations_deg: tuple[float, ...] = ()  # the ladder, bottom ring first
    ring_spacing_deg: float = 0.0  # typical step between adjacent rings (what the growing radius reads)
    ring_step_min_deg: float = 0.0
    ring_step_max_deg: float = 0.0
    ring_pattern: str = "unknown"  # uniform, blocks, irregular (several scanners interleaved?), unknown
    merged: bool = False  # the rings' steps look like two scanners interleaved
    elevation_top_deg: float | None = None  # vertical field of view: the top ring ...
    elevation_bottom_deg: float | None = None  # ... and the bottom ring
    azimuth_coverage_deg: float = 0.0  # 360: a full turn; less: a sector
    azimuth_start_deg: float | None = None  # the sector, counter-clockwise from start to end; None: 360
    azimuth_end_deg: float | None = None
    mounting_height: float | None = None  # metres above the road under the sensor
    ground_tilt_deg: float | None = None  # the road plane's tilt against the sensor's z axis
    range_p50: float = 0.0  # distance of the returns from the sensor, metres
    range_p95: float = 0.0
    range_max: float = 0.0
    intensity_min: float = 0.0
    intensity_max: float = 0.0
    intensity_p50: float = 0.0
    intensity_p99: float = 0.0
    intensity_step: float = 0.0  # smallest difference between two intensity values (the quantum)
    intensity_scale: str = "none"  # 0..1, 0..255, 0..65535, other, none (no intensity column)
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ring_spacing(self) -> float:
        """The ring spacing in radians (0.0: unknown), as ``FrameContext.ring_spacing``."""
        return float(np.deg2rad(self.ring_spacing_deg))

    @property
    def full_turn(self) -> bool:
        return self.azimuth_coverage_deg >= FULL_TURN_DEG

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["ring_elevations_deg"] = list(self.ring_elevations_deg)
        out["notes"] = list(self.notes)
        return out

    @staticmethod
    def from_dict(data) -> SensorProfile:
        """The profile ``to_dict`` wrote; raises InputError on another version or unknown keys."""
        if not isinstance(data, dict):
            raise InputError(f"sensor profile must be a JSON object, not {type(data).__name__}")
        version = data.get("version")
        if version != PROFILE_VERSION:
            raise InputError(f"sensor profile version {version!r}, expected {PROFILE_VERSION}: measure it again")
        names = {f.name for f in dataclasses.fields(SensorProfile)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise InputError(f"sensor profile has unknown key(s) {', '.join(unknown)}")
        values = dict(data)
        values["ring_elevations_deg"] = tuple(float(v) for v in data.get("ring_elevations_deg", ()))
        values["notes"] = tuple(str(v) for v in data.get("notes", ()))
        return SensorProfile(**values)

    def summary(self) -> str:
        """One line for people: beams, field of view, mounting height, range, intensity, merged."""
        parts = [f"{self.beams} beams" if self.beams else "beams unknown"]
        if self.elevation_top_deg is not None and self.elevation_bottom_deg is not None:
            parts.append(f"{self.elevation_top_deg:+.1f} to {self.elevation_bottom_deg:+.1f} deg")
        if self.ring_spacing_deg:
            parts.append(f"rings {self.ring_spacing_deg:.2f} deg apart ({self.ring_pattern})")
        parts.append("360 deg" if self.full_turn else
                     f"{self.azimuth_coverage_deg:.0f} deg sector")
        parts.append(f"{self.mounting_height:.2f} m above the road" if self.mounting_height is not None
                     else "mounting height unknown")
        parts.append(f"range p95 {self.range_p95:.0f} m, max {self.range_max:.0f} m")
        parts.append(f"intensity {self.intensity_scale}")
        if self.merged:
            parts.append("several scanners merged?")
        return ", ".join(parts)


def _frames(frames_points) -> list[np.ndarray]:
    out = []
    for p in frames_points:
        a = np.asarray(p)
        if a.ndim != 2 or a.shape[1] < 3:
            raise InputError(f"points must have shape (N, >=3), got {a.shape}")
        out.append(a)
    return out


def pick_frames(n_frames: int, count: int = MEASURED_FRAMES) -> list[int]:
    """Indices of ``count`` frames spread evenly over a scene of ``n_frames`` (all when fewer)."""
    if n_frames <= count:
        return list(range(n_frames))
    return sorted({int(round(v)) for v in np.linspace(0, n_frames - 1, count)})


def mounting_height(xyz: np.ndarray) -> tuple[float, float] | None:
    """(height of the sensor above the road, tilt of the road plane in degrees) from one frame, or
    None where too little road shows near the sensor."""
    p = np.asarray(xyz)[:, :3].astype(np.float64)
    rng = np.hypot(p[:, 0], p[:, 1])
    q = p[(rng >= GROUND_BAND[0]) & (rng <= GROUND_BAND[1]) & (p[:, 2] < 0.0)]  # NaN rows fall out
    if q.shape[0] < 3 * GROUND_MIN_CELLS:
        return None
    ij = np.floor(q[:, :2] / GROUND_CELL).astype(np.int64)
    span = int(np.ceil(2 * GROUND_BAND[1] / GROUND_CELL)) + 2
    key = (ij[:, 0] + span) * (2 * span + 1) + (ij[:, 1] + span)
    order = np.lexsort((q[:, 2], key))
    k = key[order]
    start = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    count = np.diff(np.r_[start, k.size])
    good = count >= 3
    if int(good.sum()) < GROUND_MIN_CELLS:
        return None
    low = q[order][(start + np.floor(GROUND_LOW * (count - 1)).astype(np.int64))[good]]
    plane, inliers = fit_plane_ransac(low, iterations=100, tol=0.1)
    if plane is None or int(inliers.sum()) < GROUND_MIN_CELLS or abs(plane[2]) < 0.9:
        return None
    return float(-plane_height_at(plane, np.zeros(2))), float(np.degrees(np.arccos(min(1.0, abs(plane[2])))))


def azimuth_coverage(frames: list[np.ndarray]) -> tuple[float, float | None, float | None]:
    """(degrees of azimuth that hold returns, sector start, sector end); start and end are None
    for a full turn. The sector runs counter-clockwise from start to end (the largest empty gap
    is what it leaves out)."""
    n_bins = int(round(360.0 / AZIMUTH_BIN_DEG))
    hits = np.zeros(n_bins, dtype=bool)
    for p in frames:
        xy = np.asarray(p)[:, :2].astype(np.float64)
        xy = xy[np.all(np.isfinite(xy), axis=1) & (np.hypot(xy[:, 0], xy[:, 1]) > 0.5)]
        b = np.floor((np.degrees(np.arctan2(xy[:, 1], xy[:, 0])) + 180.0) / AZIMUTH_BIN_DEG).astype(np.int64)
        hits[np.clip(b, 0, n_bins - 1)] = True
    covered = float(hits.sum() * AZIMUTH_BIN_DEG)
    if covered >= FULL_TURN_DEG or covered == 0.0:
        return covered, None, None
    # the largest run of empty bins, around the circle: the sector is everything else
    empty = ~np.concatenate([hits, hits])
    best_len, best_end, run = 0, 0, 0
    for i, e in enumerate(empty):  # 720 bins at most: a plain loop is clear and cheap
        run = run + 1 if e else 0
        if run > best_len:
            best_len, best_end = run, i
    gap_start = (best_end - best_len + 1) % n_bins
    start = (best_end + 1) % n_bins * AZIMUTH_BIN_DEG - 180.0
    end = gap_start * AZIMUTH_BIN_DEG - 180.0
    return covered, float(start), float(end)


def intensity_scale(values: np.ndarray) -> str:
    """The scale the intensities are written on, from their largest value."""
    if values.size == 0:
        return "none"
    top = float(values.max())
    if float(values.min()) < 0.0:
        return "other"
    for name, limit in (("0..1", 1.0), ("0..255", 255.0), ("0..65535", 65535.0)):
        if top <= limit * (1.0 + 1e-6):
            return name
    return "other"


def _intensity(frames: list[np.ndarray]) -> dict:
    vals = [np.asarray(p)[:, 3].astype(np.float64) for p in frames if np.asarray(p).shape[1] >= 4]
    v = np.concatenate(vals) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"intensity_scale": "none"}
    levels = np.unique(v)
    step = float(np.min(np.diff(levels))) if levels.size > 1 else 0.0
    p50, p99 = np.percentile(v, [50, 99])
    return {"intensity_min": float(v.min()), "intensity_max": float(v.max()), "intensity_p50": float(p50),
            "intensity_p99": float(p99), "intensity_step": step, "intensity_scale": intensity_scale(v)}


def _round(value, digits: int):
    return None if value is None else round(float(value), digits)


def measure_profile(frames_points, max_frames: int = MEASURED_FRAMES) -> SensorProfile:
    """The sensor profile of a scene from its frames' points ((N, >=3) or (N, 4) with intensity,
    each in the LiDAR frame with the sensor at the origin). Reads at most ``max_frames`` of them,
    spread over the scene. Raises InputError on malformed arrays or no frames."""
    frames = _frames(frames_points)
    if not frames:
        raise InputError("a sensor profile needs at least one frame")
    frames = [frames[i] for i in pick_frames(len(frames), max_frames)]
    xyz = [f[:, :3] for f in frames]
    counts = [int(f.shape[0]) for f in frames]
    notes = []

    spacings = [s for s in (ring_spacing(x) for x in xyz) if s > 0.0]
    ladder = ring_ladder(xyz)
    rings = {}
    if ladder is not None:
        steps = ladder.steps_deg
        pattern = ring_pattern(steps)
        rings = {
            "beams": ladder.beams, "ring_elevations_deg": tuple(round(float(e), 3) for e in ladder.elevations_deg),
            "ring_step_min_deg": _round(steps.min(), 4) if steps.size else 0.0,
            "ring_step_max_deg": _round(steps.max(), 4) if steps.size else 0.0,
            "ring_pattern": pattern, "merged": pattern == "irregular",
            "elevation_top_deg": _round(ladder.top_deg, 3), "elevation_bottom_deg": _round(ladder.bottom_deg, 3),
        }
        if pattern == "irregular":
            notes.append("ring steps alternate between narrow and wide: two scanners' rings interleaved?")
    else:
        notes.append("no ring structure: beam count and vertical field of view unknown")

    heights = [h for h in (mounting_height(x) for x in xyz) if h is not None]
    if not heights:
        notes.append("too little road near the sensor: mounting height unknown")
    covered, start, end = azimuth_coverage(xyz)

    dist = np.concatenate([np.linalg.norm(np.asarray(x, dtype=np.float64), axis=1) for x in xyz])
    dist = dist[np.isfinite(dist) & (dist > 0.0)]
    r50, r95 = (np.percentile(dist, [50, 95]) if dist.size else (0.0, 0.0))
    intensity = {k: (_round(v, 6) if isinstance(v, float) else v) for k, v in _intensity(frames).items()}
    return SensorProfile(
        frames=len(frames), points_per_frame=int(np.median(counts)), points_min=min(counts), points_max=max(counts),
        ring_spacing_deg=_round(np.rad2deg(np.median(spacings)), 4) if spacings else 0.0,
        mounting_height=_round(np.median([h for h, _ in heights]), 3) if heights else None,
        ground_tilt_deg=_round(np.median([t for _, t in heights]), 2) if heights else None,
        azimuth_coverage_deg=covered, azimuth_start_deg=start, azimuth_end_deg=end,
        range_p50=_round(r50, 2), range_p95=_round(r95, 2), range_max=_round(dist.max() if dist.size else 0.0, 2),
        notes=tuple(notes), **rings, **intensity,
    )
