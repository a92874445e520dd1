"""The annotation tool shows only what the assignment's tool configuration enables (headless Chromium),
and records one "action" event per user action that creates or changes a box."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.models import AnnotationEvent, AnnotationTask, Box
from tests.browser.test_annotation_tool import VIEWPORT, _drag, crowd_assignment, open_tool, state, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


def _actions(assignment) -> list[str]:
    return list(AnnotationEvent.objects.filter(assignment=assignment, kind="action").order_by("client_time", "pk")
                .values_list("data__what", flat=True))


def test_baseline_shows_no_assists_and_counts_actions(chromium, live_server, tool_scene):
    from workers.links import annotation_path

    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    assignment = crowd_assignment(task, "base-1")
    assignment.tool_config = "baseline"
    assignment.save()
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)

    # the help (first visit) and the hint line list only what the baseline has
    assert page.locator("#help").is_visible()
    help_text = page.locator("#help-keys").inner_text()
    assert "One-click mode" not in help_text and "proposal" not in help_text.lower()
    assert "Re-fit" not in help_text and "Draw mode" in help_text and "Next frame" in help_text
    assert not page.locator("#help .quickstart [data-feature='oneclick']").is_visible()
    assert page.locator("#help .quickstart [data-without='motion']").is_visible()
    page.keyboard.press("Escape")
    assert "C one-click" not in page.locator("#hint-line").inner_text()
    assert not page.locator("[data-mode=oneclick]").is_visible()
    assert page.locator("[data-mode=draw]").is_visible()
    assert page.locator("#proposal-panel").is_hidden()
    assert state(page)["features"] == ["draw"] and state(page)["trackers"] == ["copy"]
    tracker = page.locator("#set-tracker")
    assert tracker.evaluate("s => [...s.options].map(o => o.value)") == ["copy"] and tracker.is_disabled()
    page.keyboard.press("c")  # no one-click mode in the baseline
    assert state(page)["mode"] == "select"

    # draw a box, move it with three key presses, carry it to the next frame (copied as it is)
    ref = tool_scene.car(0).as_array()

    def project(p):
        return page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", [float(v) for v in p])

    a = project([ref[0] - ref[3] / 2, ref[1] - ref[4] / 2, ref[2]])
    b = project([ref[0] + ref[3] / 2, ref[1] + ref[4] / 2, ref[2]])
    page.keyboard.press("b")
    _drag(page, (a["x"], a["y"]), (b["x"], b["y"]))
    page.wait_for_function("saneTool.state().boxes.length === 1")
    assert not page.locator("#btn-refit").is_visible()  # the engine's fit is part of one-click
    page.keyboard.press("v")
    for _ in range(3):
        page.keyboard.press("w")
    drawn = np.array(state(page)["boxes"][0]["box"])
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1 && saneTool.state().boxes.length === 2", timeout=60_000)
    carried = next(b for b in state(page)["boxes"] if b["frame"] == 1)
    np.testing.assert_allclose(carried["box"], drawn, atol=1e-9)
    wait_saved(page)
    assert _actions(assignment) == ["draw", "key", "key", "key", "carry"]
    boxes = {str(b.uid): b for b in Box.objects.filter(assignment=assignment)}
    on_box = AnnotationEvent.objects.filter(assignment=assignment, kind="action", data__what="key")
    assert {str(e.box.uid) for e in on_box} == {state(page)["boxes"][0]["uid"]} and len(boxes) == 2
    context.close()
    assert not errors, errors


def test_motion_offers_its_trackers_only(chromium, live_server, tool_scene):
    from workers.links import annotation_path

    task = AnnotationTask.objects.create(scene=tool_scene.scene, frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, "motion-1")
    assignment.tool_config = "motion"
    assignment.save()
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")
    tracker = page.locator("#set-tracker")
    assert sorted(tracker.evaluate("s => [...s.options].map(o => o.value)")) == ["copy", "motion"]
    assert tracker.input_value() == "motion" and not tracker.is_disabled()
    assert not page.locator("[data-mode=oneclick]").is_visible()
    context.close()
    assert not errors, errors
