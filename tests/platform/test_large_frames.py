"""Frames of up to a million points: scripts/large_frame_bench.py (the merge of several sweeps, its
measurement through the platform's import, context, precompute and one-click, its JSON line), and the
context cache's bound in bytes. The measurement on the real data runs as the script, not here."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sane.boxes import points_in_box
from sane.synthetic import scene_with_objects
from tasks.actions import annotation as act
from tasks.actions.annotation import contexts
from tests.conftest import ROOT
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api_sequence, scene  # noqa: F401
from tests.scripts import load_script

bench = load_script("large_frame_bench")

CAR = {"cls": "Car", "box": [12.0, 4.0, 0.0, 4.2, 1.8, 1.5, 0.3]}  # parked: the same place in the world


@pytest.fixture
def driving():
    """Three frames of a parked car seen by an ego that drives and turns (poses on every frame)."""
    return scene_with_objects([CAR], n_frames=3, ego_speed=6.0, ego_yaw_rate=0.2)


def _car_box(frame):
    return np.asarray(frame.labels.boxes[0], dtype=np.float64)


def test_merged_sweeps_land_where_the_last_one_sees_the_world(driving):
    counts = [int(points_in_box(f.points[:, :3], _car_box(f)).sum()) for f in driving.frames]
    assert min(counts) > 30
    merged = bench.merge_frames(driving, 3)
    (frame,) = merged.frames
    pts = frame.points
    assert pts.shape == (sum(f.points.shape[0] for f in driving.frames), 4) and pts.dtype == np.float32
    # the parked car's points of all three sweeps lie in its box of the last one
    assert int(points_in_box(pts[:, :3], _car_box(driving.frames[-1])).sum()) >= 0.95 * sum(counts)
    np.testing.assert_allclose(frame.labels.boxes, driving.frames[-1].labels.boxes)
    assert frame.pose is not None and merged.has_poses
    # without poses the sweeps are stacked as they are (the sensor frame)
    for f in driving.frames:
        f.pose = None
    stacked = bench.merge_frames(driving, 3).frames[0]
    np.testing.assert_array_equal(stacked.points, np.concatenate([f.points for f in driving.frames]))
    assert stacked.pose is None
    with pytest.raises(ValueError, match="frames"):
        bench.merge_frames(scene_with_objects([CAR], n_frames=2), 3)


@pytest.mark.django_db
def test_the_measurement_imports_builds_precomputes_and_clicks(tmp_path, media_dir):  # noqa: F811
    source = scene_with_objects([CAR, {"cls": "Car", "box": [-9.0, -3.0, 0.0, 4.4, 1.9, 1.6, 1.2]}], n_frames=2)
    folder = bench.write_scene(bench.merge_frames(source, 2), tmp_path / "scene")
    act.clear_context_cache()
    out = bench.measure(folder, min_points=20, precompute=True)
    assert out["points"] == sum(f.points.shape[0] for f in source.frames) and out["frame"] == "world"
    assert out["payload_bytes"] > 0 and out["payload_bytes_per_point"] < 7  # gzip of 7 bytes a point
    assert out["context_bytes"] > 0 and out["context_cached_mb"] > 0
    assert out["proposals"] >= 2
    click = out["oneclick"]
    assert click["objects"] == 2 and click["recall_50"] == 1.0  # both parked cars boxed
    assert 0 < click["latency_ms_p50"] <= click["latency_ms_p95"]
    assert {"import_s", "context_build_s", "context_load_s", "precompute_s"} <= set(out)


def test_the_command_prints_one_json_line_and_leaves_nothing(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "TMPDIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "large_frame_bench.py"), "--synthetic",
                           "--frames", "2", "--no-precompute"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["data"] == "synthetic" and out["frames_merged"] == 2 and out["points"] > 100_000
    assert "precompute_s" not in out and out["oneclick"]["objects"] >= 1
    assert list(tmp_path.iterdir()) == []  # its temporary folder is gone


@pytest.mark.django_db
def test_the_context_cache_is_bounded_in_bytes_too(scene, settings):  # noqa: F811
    frames = list(scene.frames.order_by("index"))[:3]
    act.clear_context_cache()
    settings.SANE_CONTEXT_CACHE_FRAMES = 8
    for f in frames:
        contexts.frame_context(f)
    contexts.prefetch.wait_idle()
    assert contexts.cached_frame_count() >= 3
    one = contexts.context_nbytes(contexts.frame_context(frames[-1]))
    assert one > 1_000_000  # a real frame's context: megabytes
    # room for two contexts: the least recently used go, the newest stays
    settings.SANE_CONTEXT_CACHE_MB = 2.5 * one / 1e6
    act.clear_context_cache()
    for f in frames:
        contexts.frame_context(f)
        contexts.prefetch.wait_idle()
    assert contexts.cached_frame_count() <= 2 and contexts.cached_context_bytes() <= 2.5 * one
    assert contexts.is_context_cached(contexts.context_key(frames[-1]))
    # less than one context: the newest is still kept (a click must have its frame's)
    settings.SANE_CONTEXT_CACHE_MB = 0.001
    contexts.frame_context(frames[0])
    contexts.prefetch.wait_idle()
    assert contexts.cached_frame_count() == 1
