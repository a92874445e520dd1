"""What one-click precomputes once per frame, so every click costs milliseconds.

The context holds the segmentation (foreground mask and classes), the ground model, a voxel graph
of the foreground with its KD-tree (the region-growing substrate), and a coarse range image that
tells, for any place in the frame, whether the scanner saw through it, saw something in front of
it, or saw nothing there (the line-of-sight test behind the size-prior extension).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sane.errors import InputError
from sane.ground import GroundModel, estimate_ground
from sane.oneclick.params import OneClickParams
from sane.segmentation.base import SegmentationResult, get_segmenter
from sane.sensor import SensorProfile, ring_spacing

FREE, HIDDEN, UNKNOWN = 0, 1, 2


@dataclass
class RangeImage:
    """Nearest horizontal range seen per (azimuth, elevation) bin, seen from the sensor origin."""

    az_res: float  # radians per bin
    el_res: float
    el_min: float
    nearest: np.ndarray  # (n_az, n_el) float32, inf where no return

    @staticmethod
    def build(xyz: np.ndarray, az_deg: float = 0.25, el_deg: float = 0.5,
              el_range_deg=(-30.0, 10.0)) -> RangeImage:
        az_res, el_res = np.deg2rad(az_deg), np.deg2rad(el_deg)
        el_min, el_max = np.deg2rad(el_range_deg[0]), np.deg2rad(el_range_deg[1])
        n_az = int(np.ceil(2 * np.pi / az_res))
        n_el = int(np.ceil((el_max - el_min) / el_res))
        img = np.full(n_az * n_el, np.inf, dtype=np.float32)
        if xyz.shape[0]:
            ia, ie, rng = RangeImage._bins(xyz, az_res, el_res, el_min, n_az, n_el)
            ok = ie >= 0
            np.minimum.at(img, ia[ok] * n_el + ie[ok], rng[ok].astype(np.float32))
        return RangeImage(az_res, el_res, el_min, img.reshape(n_az, n_el))

    @staticmethod
    def _bins(xyz, az_res, el_res, el_min, n_az, n_el):
        rng = np.hypot(xyz[:, 0], xyz[:, 1])
        az = np.arctan2(xyz[:, 1], xyz[:, 0]) + np.pi
        el = np.arctan2(xyz[:, 2], np.maximum(rng, 1e-6))
        ia = np.minimum((az / az_res).astype(np.int64), n_az - 1)
        ie = np.floor((el - el_min) / el_res).astype(np.int64)
        ie = np.where((ie >= 0) & (ie < n_el), ie, -1)
        return ia, ie, rng

    def visibility(self, xyz: np.ndarray, margin: float = 0.25) -> np.ndarray:
        """(S,) FREE where the scanner's nearest return in that direction lies beyond the place
        (the beam passed through it), HIDDEN where something nearer blocks the view or a return
        lies at the place, UNKNOWN where the direction has no return at all."""
        q = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        n_az, n_el = self.nearest.shape
        ia, ie, rng = self._bins(q, self.az_res, self.el_res, self.el_min, n_az, n_el)
        out = np.full(q.shape[0], UNKNOWN, dtype=np.int8)
        ok = ie >= 0
        seen = self.nearest[ia[ok], ie[ok]]
        state = np.where(seen > rng[ok] + margin, FREE, HIDDEN).astype(np.int8)
        state[~np.isfinite(seen)] = UNKNOWN
        out[ok] = state
        return out


@dataclass
class FrameContext:
    """Everything one-click needs about a frame, built once by ``build_context``."""

    points: np.ndarray  # (N, >=3) the frame's points as given
    segmentation: SegmentationResult
    ground: GroundModel
    fg_index: np.ndarray  # (F,) indices of the finite foreground points into ``points``
    fg_xyz: np.ndarray  # (F, 3) float64
    voxel: float
    vox_centres: np.ndarray  # (V, 3) mean of each foreground voxel's points
    vox_of_fg: np.ndarray  # (F,) voxel of each foreground point
    vox_order: np.ndarray  # (F,) foreground points sorted by voxel
    vox_start: np.ndarray  # (V + 1,) CSR offsets into vox_order
    vox_range: np.ndarray  # (V,) horizontal range of each voxel from the sensor
    vox_hag: np.ndarray  # (V,) height of each voxel above the ground
    grow_xyz: np.ndarray  # (V, 3) vox_centres with z multiplied by z_scale: the growing space
    z_scale: float
    tree: cKDTree | None  # over grow_xyz
    range_image: RangeImage
    bounds: np.ndarray  # (2, 3) min and max of the finite points
    segmenter: str = ""
    timings_ms: dict = field(default_factory=dict)
    ring_spacing: float = 0.0  # radians between the scanner's rings: the profile's, else read from the points
    sensor: SensorProfile | None = None  # the scene's measured scanner, when the caller has it

    @property
    def n_voxels(self) -> int:
        return int(self.vox_centres.shape[0])

    def radius_per_metre(self, params: OneClickParams) -> float:
        """The growing radius's share of the range for this frame's scanner: the parameter, or
        ``ring_gap_factor`` ring spacings where the rings lie further apart (a 32-beam scanner)."""
        return max(params.radius_per_metre, params.ring_gap_factor * self.ring_spacing)

    def to_grow(self, xyz) -> np.ndarray:
        """A position in the growing space (z scaled)."""
        q = np.array(xyz, dtype=np.float64)
        q[..., 2] *= self.z_scale
        return q

    def voxel_points(self, voxels: np.ndarray) -> np.ndarray:
        """Indices into ``fg_xyz`` of the points of the given voxels."""
        v = np.asarray(voxels, dtype=np.int64)
        if v.size == 0:
            return np.zeros(0, dtype=np.int64)
        starts, ends = self.vox_start[v], self.vox_start[v + 1]
        lengths = ends - starts
        offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
        return self.vox_order[np.arange(lengths.sum()) + offsets]


def _resolve_segmenter(segmenter):
    if segmenter is None or isinstance(segmenter, str):
        return get_segmenter(segmenter or "geometric")
    return segmenter


def build_context(points, segmenter=None, params: OneClickParams | None = None,
                  segmentation: SegmentationResult | None = None,
                  sensor: SensorProfile | None = None) -> FrameContext:
    """Segment the frame (or take a given ``segmentation``) and index its foreground.

    ``segmenter`` is a Segmenter, a registered name, or None for the geometric one. Non-finite
    points are kept in ``points`` (indices stay the frame's) but never enter the foreground.
    ``sensor``: the scene's measured profile (``sane.sensor``); None: what the context needs
    about the scanner is read from this frame's points.
    """
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    prm = params or OneClickParams()
    timings = {}
    t0 = time.perf_counter()
    seg_name = ""
    if segmentation is None:
        seg = _resolve_segmenter(segmenter)
        seg_name = getattr(seg, "name", type(seg).__name__)
        segmentation = seg.segment(p)
    else:
        seg_name = str(segmentation.info.get("segmenter", ""))
    if segmentation.class_ids.shape[0] != p.shape[0]:
        raise InputError("segmentation does not cover every point of the frame")
    timings["segment"] = (time.perf_counter() - t0) * 1000.0

    t1 = time.perf_counter()
    xyz_all = p[:, :3].astype(np.float64)
    finite = np.all(np.isfinite(xyz_all), axis=1)
    ground = segmentation.ground
    if not isinstance(ground, GroundModel):
        ground = estimate_ground(xyz_all[finite])
    timings["ground"] = (time.perf_counter() - t1) * 1000.0

    t2 = time.perf_counter()
    fg_index = np.flatnonzero(segmentation.foreground & finite)
    fg_xyz = xyz_all[fg_index]
    v = prm.voxel
    if fg_xyz.shape[0]:
        keys = np.floor(fg_xyz / v).astype(np.int64)
        keys -= keys.min(axis=0)
        span = keys.max(axis=0) + 1
        flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
        _, vox_of_fg, counts = np.unique(flat, return_inverse=True, return_counts=True)
        n_vox = counts.shape[0]
        centres = np.zeros((n_vox, 3))
        for k in range(3):
            centres[:, k] = np.bincount(vox_of_fg, weights=fg_xyz[:, k], minlength=n_vox)
        centres /= counts[:, None]
        order = np.argsort(vox_of_fg, kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)])
        grow_xyz = centres * np.array([1.0, 1.0, prm.grow_z_scale])
        tree = cKDTree(grow_xyz)
    else:
        vox_of_fg = np.zeros(0, dtype=np.int64)
        centres = np.zeros((0, 3))
        grow_xyz = centres
        order = np.zeros(0, dtype=np.int64)
        start = np.zeros(1, dtype=np.int64)
        tree = None
    timings["index"] = (time.perf_counter() - t2) * 1000.0

    t3 = time.perf_counter()
    rimg = RangeImage.build(xyz_all[finite])
    timings["range_image"] = (time.perf_counter() - t3) * 1000.0
    rings = sensor.ring_spacing if sensor is not None and sensor.ring_spacing > 0 else ring_spacing(xyz_all)
    bounds = (np.stack([xyz_all[finite].min(axis=0), xyz_all[finite].max(axis=0)])
              if finite.any() else np.zeros((2, 3)))
    timings["total"] = (time.perf_counter() - t0) * 1000.0
    return FrameContext(
        points=p, segmentation=segmentation, ground=ground, fg_index=fg_index, fg_xyz=fg_xyz,
        voxel=v, vox_centres=centres, vox_of_fg=vox_of_fg, vox_order=order, vox_start=start,
        vox_range=np.hypot(centres[:, 0], centres[:, 1]), vox_hag=ground.height_above(centres),
        grow_xyz=grow_xyz, z_scale=prm.grow_z_scale, tree=tree, range_image=rimg,
        bounds=bounds, segmenter=seg_name, timings_ms=timings, ring_spacing=rings, sensor=sensor,
    )
