#!/usr/bin/env python3
"""Frames of up to a million points (issue 27): import, stored context, precompute, one-click and payload.

    python scripts/large_frame_bench.py                                     # 8 KITTI tracking sweeps merged
    python scripts/large_frame_bench.py --data ../shared/data/aimotive/highway_night --frames 8
    python scripts/large_frame_bench.py --synthetic --frames 8              # no data needed

``--frames`` consecutive frames of a real sequence (``--data``, ``--scene``, ``--start``) are merged into
one frame, as several sweeps or merged LiDARs arrive: each frame's points are moved into the LiDAR
frame of the last one with the frames' poses (world_from_lidar), or stacked as they are when the
scene has no poses (``"frame": "sensor"``: the moving ego then smears the static world); the last
frame's boxes label it. The merged frame is written as a ``sane-scene`` folder in a temporary folder
(never in the repository) and imported through the platform's own import path
(``tasks.actions.importing``) into a temporary SQLite database and media folder, then:

- ``import_s``: reading and importing it (validation, the stored points, the web payload);
- ``payload_bytes``: the tool's point payload (``sane.payload``), and per point;
- ``context_build_s``: the one-click context built and stored (what the first click or precompute
  pays once for all processes), ``context_bytes`` stored, ``context_load_s`` loaded back (what
  another process pays), ``context_cached_mb`` its arrays in a process's memory;
- ``precompute_s``: the precompute job of the frame (learned segmentation, proposals); ``--no-precompute``
  skips it;
- ``oneclick``: one-click on the frame's scored objects (the benchmarks' protocol: Car, Van, Truck,
  Pedestrian, Cyclist with at least ``--min-points`` points, the simulated click), latency p50 / p95
  on the stored context, and the boxes' mean IoU / recall for information (moving objects smear
  over merged sweeps, so these are no accuracy figures).

Prints one JSON line. The first render of such a frame in the browser is measured by
``tests/browser/test_large_frame.py`` (printed, never asserted on time).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sane.scene import Frame, Scene  # noqa: E402

SCORED = ("Car", "Van", "Truck", "Pedestrian", "Cyclist")


def default_data() -> Path:
    env = os.environ.get("SANE_DATA_DIR")
    return (Path(env) if env else ROOT.parent / "shared" / "data") / "kitti" / "tracking"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=str(default_data()), help="a sequence folder (default: KITTI tracking)")
    p.add_argument("--scene", default=None, help="the scene (sequence) to merge: default the first long enough")
    p.add_argument("--frames", type=int, default=8, help="consecutive frames merged into one (default 8)")
    p.add_argument("--start", type=int, default=0, help="the first frame merged (position in the scene)")
    p.add_argument("--synthetic", action="store_true", help="merge frames of a synthetic street instead")
    p.add_argument("--min-points", type=int, default=20, help="points a scored object needs (default 20)")
    p.add_argument("--no-precompute", dest="precompute", action="store_false", help="skip the precompute job")
    args = p.parse_args(argv)
    if args.frames < 1 or args.start < 0:
        p.error("--frames must be >= 1 and --start >= 0")
    return args


def merge_frames(scene: Scene, n: int, start: int = 0) -> Scene:
    """One frame holding the points of ``scene``'s frames ``start .. start + n - 1``: each moved into
    the last one's LiDAR frame by the poses (stacked as they are without poses), labelled with the
    last frame's boxes. Raises ValueError when the scene has fewer frames."""
    frames = scene.frames[start:start + n]
    if len(frames) < n:
        raise ValueError(f"scene {scene.scene_id} has {len(scene.frames)} frames, {start + n} needed")
    last = frames[-1]
    posed = all(f.pose is not None for f in frames)
    lidar_from_world = np.linalg.inv(np.asarray(last.pose, dtype=np.float64)) if posed else None
    parts = []
    for f in frames:
        pts = np.asarray(f.points, dtype=np.float32)
        if posed:
            t = lidar_from_world @ np.asarray(f.pose, dtype=np.float64)
            moved = pts.copy()
            moved[:, :3] = (pts[:, :3].astype(np.float64) @ t[:3, :3].T + t[:3, 3]).astype(np.float32)
            pts = moved
        parts.append(pts[:, :4])
        f.drop_points()
    merged = np.ascontiguousarray(np.concatenate(parts), dtype=np.float32)
    frame = Frame(scene_id=f"{scene.scene_id}-merged", index=0,
                  frame_id=f"{frames[0].frame_id}-{last.frame_id}", load_points=lambda: merged,
                  labels=last.labels, pose=None if not posed else np.asarray(last.pose, dtype=np.float64),
                  timestamp=last.timestamp, calib=last.calib)
    return Scene(scene_id=f"{scene.scene_id}-merged{n}", layout="json", frames=[frame], source=scene.source)


def source_scene(args) -> Scene:
    """The scene whose frames are merged: ``--scene`` of ``--data`` (the first long enough), or a
    synthetic street."""
    need = args.start + args.frames
    if args.synthetic:
        from sane.synthetic import SyntheticConfig, make_scene

        return make_scene(SyntheticConfig(seed=0, n_frames=need))
    from sane.io import load_dataset

    scenes = load_dataset(args.data)
    for s in scenes:
        if (args.scene is None or s.scene_id == args.scene or s.scene_id.endswith(str(args.scene))) \
                and len(s.frames) >= need:
            return s
    raise SystemExit(f"no scene of {args.data} has {need} frames" + (f" named {args.scene}" if args.scene else ""))


def write_scene(scene: Scene, folder: Path) -> Path:
    """The merged scene as a ``sane-scene`` folder; returns the folder."""
    from sane.io import write_json_scene

    folder.mkdir(parents=True, exist_ok=True)
    write_json_scene(folder / "scene.json", scene, points_dir=folder / "points")
    return folder


def _pct(values, q) -> float:
    return round(float(np.percentile(values, q)), 2) if len(values) else 0.0


def measure(folder: Path, min_points: int = 20, precompute: bool = True) -> dict:
    """Import the one-frame scene at ``folder`` into the configured database and storage, then time
    its context, precompute and one-click (Django must be set up; see the module docstring)."""
    from django.core.files.storage import default_storage

    from sane.boxes import points_in_box
    from sane.iou import bev_iou
    from sane.metrics import simulated_click
    from sane.oneclick import OneClickParams, one_click
    from tasks.actions import precompute as pre
    from tasks.actions.annotation import contexts
    from tasks.actions.importing import import_engine_scene, load_for_import
    from tasks.models import Project, ReferenceBox

    t0 = time.perf_counter()
    (scene,) = load_for_import(folder)
    project, _ = Project.objects.get_or_create(name="large-frame-bench")
    result = import_engine_scene(project, scene)
    import_s = time.perf_counter() - t0
    if result.scene is None:
        raise SystemExit(f"import failed: {result.error}")
    frame = result.scene.frames.get()
    out = {"points": frame.point_count, "frame": "world" if result.scene.has_poses else "sensor",
           "import_s": round(import_s, 2), "payload_bytes": frame.payload_bytes,
           "payload_bytes_per_point": round(frame.payload_bytes / max(frame.point_count, 1), 2)}

    contexts.clear_context_cache()
    t0 = time.perf_counter()
    ctx = contexts.load_or_build_context(frame)
    out["context_build_s"] = round(time.perf_counter() - t0, 2)
    name = contexts.context_storage_name(frame)
    out["context_bytes"] = default_storage.size(name) if default_storage.exists(name) else 0
    t0 = time.perf_counter()
    ctx = contexts.load_or_build_context(frame)
    out["context_load_s"] = round(time.perf_counter() - t0, 2)
    out["context_cached_mb"] = round(contexts.context_nbytes(ctx) / 1e6, 1)
    if precompute:
        t0 = time.perf_counter()
        info = pre.precompute_frame(frame.pk, pre.model_version())
        out["precompute_s"] = round(time.perf_counter() - t0, 2)
        out["proposals"] = int(info.get("proposals", 0))
        frame.refresh_from_db()
        contexts.clear_context_cache()
        ctx = contexts.frame_context(frame)  # what a click loads now: precompute's stored context

    pts = ctx.points
    params = OneClickParams()
    lat, ious = [], []
    for ref in ReferenceBox.objects.filter(frame=frame, class_name__in=SCORED).order_by("pk"):
        box = ref.as_array()
        if int(points_in_box(pts[:, :3], box).sum()) < min_points:
            continue
        click = simulated_click(pts[:, :3], box)
        if click is None:
            continue
        t0 = time.perf_counter()
        res = one_click(ctx, click, params)
        lat.append((time.perf_counter() - t0) * 1000.0)
        ious.append(float(bev_iou(res.box, box)) if res.ok and res.box is not None else 0.0)
    hits = [v for v in ious if v > 0]
    out["oneclick"] = {"objects": len(lat), "latency_ms_p50": _pct(lat, 50), "latency_ms_p95": _pct(lat, 95),
                       "mean_iou": round(float(np.mean(hits)), 3) if hits else 0.0,
                       "recall_50": round(float(np.mean([v >= 0.5 for v in ious])), 3) if ious else 0.0}
    return out


def setup_django(var: Path) -> None:
    """A fresh SQLite database and media folder under ``var``, migrated."""
    os.environ["SANE_VAR_DIR"] = str(var)
    os.environ["DATABASE_URL"] = f"sqlite:///{var / 'db.sqlite3'}"
    os.environ["MEDIA_ROOT"] = str(var / "media")
    for name in ("SANE_S3_BUCKET", "CELERY_BROKER_URL"):
        os.environ.pop(name, None)
    os.environ.setdefault("DJANGO_SETTINGS_MODULE", "sane_platform.settings")
    import django
    from django.core.management import call_command

    django.setup()
    call_command("migrate", verbosity=0, interactive=False)


def main(argv=None) -> int:
    args = parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="sane-large-frame-"))
    try:
        source = source_scene(args)
        t0 = time.perf_counter()
        merged = merge_frames(source, args.frames, args.start)
        folder = write_scene(merged, tmp / "scene")
        merge_s = time.perf_counter() - t0
        setup_django(tmp / "var")
        out = {"data": "synthetic" if args.synthetic else str(args.data), "scene": source.scene_id,
               "frames_merged": args.frames, "start": args.start, "merge_s": round(merge_s, 2),
               "point_file_bytes": sum(p.stat().st_size for p in (folder / "points").iterdir())}
        out.update(measure(folder, args.min_points, args.precompute))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
