"""Save a built ``FrameContext`` and load it back, so a frame's context is built once for all processes.

Only what costs time to compute is saved: the ground height map (the grey morphology behind it
is most of a build), the foreground voxel index (a sort of the foreground) and the range image.
What is cheap and derivable from those and the frame's points is rebuilt on load: the foreground
xyz, the voxels' range and height above ground, the growing space and its KD-tree, the bounds.
Everything rebuilt is computed by the same operations as in ``build_context``, so a loaded context
gives bit-identical one-click results. Index arrays are saved as int32 and read back as int64.
"""

from __future__ import annotations

import io
import json
import time
import zipfile

import numpy as np
from scipy.spatial import cKDTree

from sane import __version__
from sane.errors import InputError
from sane.ground import GroundModel
from sane.oneclick.context import FrameContext, RangeImage
from sane.segmentation.base import SegmentationResult
from sane.sensor import SensorProfile

# bump when the saved layout or anything build_context computes changes: older files are then ignored
CONTEXT_FORMAT = 2


def context_version() -> str:
    """Names the saved-context layout and the engine that built it (part of a stored context's key)."""
    return f"ctx{CONTEXT_FORMAT}-sane{__version__}"


def _idx32(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.size and (a.min() < 0 or a.max() > np.iinfo(np.int32).max):
        return a.astype(np.int64)
    return a.astype(np.int32)


def context_to_bytes(ctx: FrameContext) -> bytes:
    """The expensive parts of ``ctx`` as an (uncompressed) .npz blob."""
    seg = ctx.segmentation
    conf = np.asarray(seg.confidence, dtype=np.float32)
    meta = {
        "format": CONTEXT_FORMAT, "n_points": int(ctx.points.shape[0]), "voxel": float(ctx.voxel),
        "z_scale": float(ctx.z_scale), "segmenter": ctx.segmenter, "seg_info": seg.info,
        "ground_cell": float(ctx.ground.cell), "ground_info": ctx.ground.info,
        "range": [float(ctx.range_image.az_res), float(ctx.range_image.el_res), float(ctx.range_image.el_min)],
        "confidence_ones": bool(np.all(conf == 1.0)), "ring_spacing": float(ctx.ring_spacing),
        "sensor": None if ctx.sensor is None else ctx.sensor.to_dict(),
    }
    arrays = {
        "meta": np.frombuffer(json.dumps(meta, default=str).encode(), dtype=np.uint8),
        "class_ids": np.asarray(seg.class_ids, dtype=np.int8),
        "ground_origin": np.asarray(ctx.ground.origin, dtype=np.float64),
        "ground_heights": np.asarray(ctx.ground.heights, dtype=np.float64),
        "ground_observed": np.asarray(ctx.ground.observed, dtype=bool),
        "fg_index": _idx32(ctx.fg_index),
        "vox_centres": np.asarray(ctx.vox_centres, dtype=np.float64),
        "vox_of_fg": _idx32(ctx.vox_of_fg),
        "vox_order": _idx32(ctx.vox_order),
        "vox_start": _idx32(ctx.vox_start),
        "range_nearest": np.asarray(ctx.range_image.nearest, dtype=np.float32),
        "bounds": np.asarray(ctx.bounds, dtype=np.float64),
    }
    if not meta["confidence_ones"]:
        arrays["confidence"] = conf
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


_REQUIRED = {"class_ids", "ground_origin", "ground_heights", "ground_observed", "fg_index", "vox_centres",
             "vox_of_fg", "vox_order", "vox_start", "range_nearest", "bounds"}


def _sensor(data) -> SensorProfile | None:
    """The profile the context was built with; None when there was none or it is of another version
    (the ring spacing it gave is kept in ``ring_spacing`` all the same)."""
    if data is None:
        return None
    try:
        return SensorProfile.from_dict(data)
    except InputError:
        return None


def context_from_bytes(blob: bytes, points, segmentation: SegmentationResult | None = None) -> FrameContext:
    """The context saved by ``context_to_bytes`` for the frame ``points``.

    ``segmentation``, when given, must be the one the context was built from (its class ids are
    compared). Raises InputError when the blob is unreadable, of another format, or not this frame's.
    """
    t0 = time.perf_counter()
    p = np.asarray(points)
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        meta = json.loads(a.pop("meta").tobytes().decode())
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:  # truncated or foreign
        raise InputError(f"stored one-click context unreadable: {exc}") from None
    missing = _REQUIRED - set(a)
    if missing:
        raise InputError(f"stored one-click context lacks {sorted(missing)}")
    if meta.get("format") != CONTEXT_FORMAT:
        raise InputError(f"stored one-click context has format {meta.get('format')}, expected {CONTEXT_FORMAT}")
    if p.ndim != 2 or p.shape[1] < 3 or meta["n_points"] != p.shape[0]:
        raise InputError("stored one-click context is not of this frame (point count differs)")
    class_ids = a["class_ids"]
    if segmentation is None:
        conf = (np.ones(p.shape[0], dtype=np.float32) if meta["confidence_ones"] or "confidence" not in a
                else a["confidence"])
        segmentation = SegmentationResult(class_ids, conf, info=meta["seg_info"])
    elif not np.array_equal(segmentation.class_ids, class_ids):
        raise InputError("stored one-click context was built from another segmentation")
    ground = GroundModel(a["ground_origin"], meta["ground_cell"], a["ground_heights"], a["ground_observed"],
                         info=meta["ground_info"])
    if segmentation.ground is None:
        segmentation.ground = ground
    fg_index = a["fg_index"].astype(np.int64)
    fg_xyz = p[:, :3].astype(np.float64)[fg_index] if fg_index.size else np.zeros((0, 3))
    centres = a["vox_centres"]
    z_scale = meta["z_scale"]
    if centres.shape[0]:
        grow_xyz = centres * np.array([1.0, 1.0, z_scale])
        tree = cKDTree(grow_xyz)
    else:
        grow_xyz, tree = centres, None
    az_res, el_res, el_min = meta["range"]
    ctx = FrameContext(
        points=p, segmentation=segmentation, ground=ground, fg_index=fg_index, fg_xyz=fg_xyz,
        voxel=meta["voxel"], vox_centres=centres, vox_of_fg=a["vox_of_fg"].astype(np.int64),
        vox_order=a["vox_order"].astype(np.int64), vox_start=a["vox_start"].astype(np.int64),
        vox_range=np.hypot(centres[:, 0], centres[:, 1]), vox_hag=ground.height_above(centres),
        grow_xyz=grow_xyz, z_scale=z_scale, tree=tree,
        range_image=RangeImage(az_res, el_res, el_min, a["range_nearest"]),
        bounds=a["bounds"], segmenter=meta["segmenter"], timings_ms={},
        ring_spacing=float(meta.get("ring_spacing", 0.0)), sensor=_sensor(meta.get("sensor")),
    )
    ctx.timings_ms["load"] = (time.perf_counter() - t0) * 1000.0
    return ctx
