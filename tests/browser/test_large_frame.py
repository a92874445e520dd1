"""A frame of about a million points in the annotation tool (headless Chromium, live server): eight
KITTI tracking sweeps merged with their poses where the shared data is, else nine frames of the
synthetic street (``scripts/large_frame_bench.py``'s merge), imported through the platform's import.

The tool must open it, draw every point and box an object on it with one click. The figures (points,
payload bytes, the payload's fetch, the first render, the one-click round trip) are printed as one
JSON line: measured, never asserted on time."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.boxes import points_in_box
from sane.iou import bev_iou
from tasks.actions import annotation as act
from tasks.models import AnnotationTask, ReferenceBox
from tests.browser.test_annotation_tool import VIEWPORT, crowd_assignment, open_tool, simulated_click, state
from tests.conftest import IN_CI, shared_data_dir
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.scripts import load_script

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

TARGET_POINTS = 950_000
VEHICLES = ("Car", "Van", "Truck")


def _source():
    """(engine scene to merge, frames to merge, real?): KITTI tracking 0000 with the data, else synthetic."""
    tracking = shared_data_dir() / "kitti" / "tracking"
    if (tracking / "training" / "velodyne" / "0000").is_dir():
        from sane.io import load_dataset

        return next(s for s in load_dataset(tracking) if s.scene_id.endswith("0000")), 8, True
    if IN_CI:
        pytest.fail(f"the KITTI tracking sample is missing at {tracking} -- required under CI=true")
    from sane.synthetic import SyntheticConfig, make_scene

    return make_scene(SyntheticConfig(seed=0, n_frames=9)), 9, False


@pytest.fixture
def large_scene(media_dir):  # noqa: F811
    from tasks.actions.importing import import_engine_scene
    from tasks.models import Project

    act.clear_context_cache()
    bench = load_script("large_frame_bench")
    source, n, real = _source()
    merged = bench.merge_frames(source, n)
    assert merged.frames[0].points.shape[0] >= TARGET_POINTS
    project, _ = Project.objects.get_or_create(name="large")
    result = import_engine_scene(project, merged)
    return result.scene, n, real


def _best_seen(scene, n=2):
    """The ``n`` reference objects of the merged frame with the most points: ones a click can box."""
    from tasks.actions.frames import load_frame_points

    frame = scene.frames.get()
    pts = load_frame_points(frame)[:, :3].astype(np.float64)
    rows = list(ReferenceBox.objects.filter(frame=frame, class_name__in=VEHICLES + ("Cyclist", "Pedestrian")))
    return sorted(rows, key=lambda r: (-int(points_in_box(pts, r.as_array()).sum()), r.pk))[:n]


def _click_at(page, frame, ref):
    """Where the bird's-eye view shows the object's simulated click (zoomed out when it lies outside)."""
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", simulated_click(frame, ref))
    if not at["inside"]:
        page.evaluate("saneTool.app.viewer.bevHalf = 80; saneTool.app.viewer.resize()")
        at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", simulated_click(frame, ref))
    assert at["inside"]
    return at


def test_a_million_point_frame_opens_renders_and_one_clicks(chromium, live_server, large_scene):
    from workers.links import annotation_path

    scene, merged, real = large_scene
    frame = scene.frames.get()
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, "large-1")
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")
    metrics = page.evaluate("saneTool.metrics")
    drawn = page.evaluate("saneTool.app.viewer.points.geometry.attributes.position.count")
    assert drawn == frame.point_count  # every point reached the screen (none dropped by the payload)
    fetch = page.evaluate("""() => {
        const e = performance.getEntriesByType('resource').find((r) => r.name.includes('/frames/0/points'));
        return e ? {start: e.startTime, end: e.responseEnd, bytes: e.transferSize} : null; }""")

    # one click on the best-seen object boxes it (objects that moved smear over merged sweeps: the
    # box needs only to overlap it)
    ref, second = _best_seen(scene)
    at = _click_at(page, frame, ref)
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 1", timeout=60_000)
    box = state(page)["boxes"][0]
    assert box["source"] == "one_click" and bev_iou(np.array(box["box"]), ref.as_array()) > 0.0
    # the first click built the frame's context (nothing precomputed it); a second one finds it
    at = _click_at(page, frame, second)
    page.keyboard.press("v")
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 2", timeout=60_000)
    clicked = page.evaluate("saneTool.metrics")
    context.close()
    # the same first render on a 20 Mbit/s line (fresh cache), as test_tool_first_hour measures it
    context = chromium.new_context(viewport=VIEWPORT)
    slow = context.new_page()
    cdp = context.new_cdp_session(slow)
    cdp.send("Network.enable")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 20, "downloadThroughput": 20e6 / 8,
                                                  "uploadThroughput": 20e6 / 8})
    slow.goto(live_server.url + annotation_path(assignment))
    slow.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=120_000)
    slow_render = slow.evaluate("saneTool.metrics.first_render_ms")
    print("LARGE_FRAME", json.dumps({
        "source": "kitti-tracking-0000" if real else "synthetic", "frames_merged": merged,
        "points": frame.point_count, "payload_bytes": frame.payload_bytes,
        "payload_fetch_ms": round(fetch["end"] - fetch["start"], 1) if fetch else None,
        "payload_done_ms": round(fetch["end"], 1) if fetch else None,
        "first_render_ms": round(metrics["first_render_ms"], 1),
        "render_after_payload_ms": round(metrics["first_render_ms"] - fetch["end"], 1) if fetch else None,
        "first_render_20mbit_ms": round(slow_render, 1),
        "oneclick_cold_roundtrip_ms": round(clicked["oneclick_ms"][0], 1),
        "oneclick_cold_server_ms": clicked["oneclick_server_ms"][0],
        "oneclick_roundtrip_ms": round(clicked["oneclick_ms"][-1], 1),
        "oneclick_server_ms": clicked["oneclick_server_ms"][-1],
        "oneclick_iou": round(float(bev_iou(np.array(box["box"]), ref.as_array())), 3),
    }))
    context.close()
    assert not errors, errors
