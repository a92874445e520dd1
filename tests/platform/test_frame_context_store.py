"""A frame's one-click context is built once for all processes: precompute (or the first process to need
it) stores it in the default storage, and a process with an empty cache loads it instead of building it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sane.oneclick import build_context, one_click
from tasks.actions import annotation as act
from tasks.actions import precompute
from tasks.actions.annotation import contexts
from tasks.actions.frames import load_frame_points
from tasks.models import Frame, Scene
from tests.platform.fixtures import SYNTHETIC, import_test_scenes, media_dir  # noqa: F401
from tests.platform.test_api import first_car, make_assignment, simulated_click

pytestmark = pytest.mark.django_db


@pytest.fixture
def scene(media_dir):
    act.clear_context_cache()
    import_test_scenes(SYNTHETIC, "p", frames=2)
    yield Scene.objects.get()
    act.clear_context_cache()


def _stored(media_dir, frame) -> bool:
    return (media_dir / contexts.context_storage_name(frame)).is_file()


def _clicks(ctx, n=12):
    return list(ctx.fg_xyz[:: max(1, ctx.fg_xyz.shape[0] // n)]) + [np.array([5.0, 40.0, 30.0])]


def _same(a, b):
    a, b = a.to_dict(), b.to_dict()
    a["diagnostics"].pop("ms", None)
    b["diagnostics"].pop("ms", None)
    assert a == b


def test_precompute_stores_the_context_and_a_fresh_process_loads_it(scene, media_dir):
    frame = scene.frames.get(index=0)
    precompute.precompute_frame(frame.pk, precompute.model_version())
    frame.refresh_from_db()
    assert frame.segmentation_file and _stored(media_dir, frame)
    act.clear_context_cache()  # a fresh process
    loaded = act.frame_context(frame)
    assert "load" in loaded.timings_ms and "total" not in loaded.timings_ms  # loaded, not built
    assert loaded.segmentation.info.get("segmenter") == "precomputed"
    points = load_frame_points(frame)
    built = build_context(points, segmentation=contexts._stored_segmentation(frame, points.shape[0]))
    for click in _clicks(built):
        _same(one_click(built, click), one_click(loaded, click))


def test_first_process_builds_and_stores_it_for_the_others(scene, media_dir):
    frame = scene.frames.get(index=1)
    assert not _stored(media_dir, frame)
    built = act.frame_context(frame)
    assert "total" in built.timings_ms and _stored(media_dir, frame)
    act.clear_context_cache()
    loaded = act.frame_context(frame)
    assert "load" in loaded.timings_ms
    for click in _clicks(built):
        _same(one_click(built, click), one_click(loaded, click))


def test_first_click_of_a_fresh_process_only_loads(scene, media_dir):
    a = make_assignment(scene, end=1)
    frame, ref = first_car(scene)
    click = simulated_click(frame, ref)
    act.frame_context(frame)  # stored by a process before
    act.clear_context_cache()
    started = time.perf_counter()
    res = act.one_click_at(a, 0, click)
    ms = (time.perf_counter() - started) * 1000.0
    assert res["ok"] and not res["context_cached"]
    assert "load" in act.frame_context(frame).timings_ms
    print(f"first click with a stored context: {ms:.1f} ms (engine {res['ms']} ms)")


def test_a_changed_file_or_engine_version_is_another_name(scene, monkeypatch):
    frame = scene.frames.get(index=0)
    name = contexts.context_storage_name(frame)
    frame.segmentation_file.name = "segmentation/scene-1/000000_x.seg.gz"
    assert contexts.context_storage_name(frame) != name
    frame = Frame.objects.get(pk=frame.pk)
    frame.point_file.name = frame.point_file.name + ".new"
    assert contexts.context_storage_name(frame) != name
    frame = Frame.objects.get(pk=frame.pk)
    monkeypatch.setattr(contexts, "context_version", lambda: "ctx999")
    assert contexts.context_storage_name(frame) != name


def test_a_broken_stored_context_is_rebuilt(scene, media_dir):
    frame = scene.frames.get(index=0)
    path = media_dir / contexts.context_storage_name(frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"truncated")
    ctx = act.frame_context(frame)
    assert "total" in ctx.timings_ms and ctx.n_voxels > 0
    act.clear_context_cache()
    assert "load" in act.frame_context(frame).timings_ms  # the rebuilt one replaced it
