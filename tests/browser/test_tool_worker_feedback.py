"""What the tool tells a worker, in headless Chromium on the scene of conftest.tool_scene (real KITTI
when present, synthetic otherwise): one toast at a time, away from the side and front views; a
submitted assignment opened again says it is read-only and offers nothing to change or submit;
Submit names the frames left empty between frames with boxes (issue 26, points 8-10)."""

from __future__ import annotations

import pytest
from django.utils import timezone

from tasks.models import AnnotationTask, Assignment, Box, ReferenceBox
from tests.browser.test_annotation_tool import VIEWPORT, crowd_assignment, open_tool, state, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


def _link(live_server, assignment) -> str:
    from workers.links import annotation_path

    return live_server.url + annotation_path(assignment)


def _rect(page, selector) -> dict:
    return page.evaluate(f"(() => {{ const r = document.querySelector('{selector}').getBoundingClientRect(); "
                         "return {left: r.left, top: r.top, right: r.right, bottom: r.bottom}; })()")


def _overlap(a: dict, b: dict) -> bool:
    return a["left"] < b["right"] and b["left"] < a["right"] and a["top"] < b["bottom"] and b["top"] < a["bottom"]


def test_one_toast_at_a_time_away_from_the_side_and_front_views(chromium, live_server, tool_scene):
    from tasks.actions import precompute

    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, "toasts")
    precompute.precompute_frame(scene.frames.get(index=0).pk, precompute.model_version())
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    page.wait_for_function("saneTool.state().proposals.length > 0", timeout=30_000)
    shown = len(state(page)["proposals"])

    # J four times in a row: one toast, updated in place to the last proposal
    for _ in range(4):
        page.keyboard.press("j")
    toasts = page.locator(".toast")
    assert toasts.count() == 1
    last = (4 - 1) % shown + 1
    assert toasts.first.inner_text().startswith(f"Proposal {last} of {shown}")
    # another kind of message replaces it too: still one
    page.keyboard.press("x")  # delete with nothing selected
    assert toasts.count() == 1 and "Select a box first" in toasts.first.inner_text()

    # it covers neither the side view nor the front view (nor the bird's-eye view): it sits in the 3D view
    toast = _rect(page, ".toast")
    for view in ("#view-side", "#view-front", "#view-bev"):
        assert not _overlap(toast, _rect(page, view)), view
    main = _rect(page, "#view-main")
    assert main["left"] <= toast["left"] and toast["right"] <= main["right"] and toast["bottom"] <= main["bottom"]

    # and it goes away by itself
    page.wait_for_function("document.querySelectorAll('.toast').length === 0", timeout=15_000)
    context.close()
    assert not errors, errors


def test_a_submitted_assignment_opens_read_only_and_says_so(chromium, live_server, tool_scene):
    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    assignment = crowd_assignment(task, "read-only")
    ref = tool_scene.car(1)
    Box.objects.create(assignment=assignment, frame=ref.frame, track_id=ref.track_id, class_name="Car",
                       source=Box.Source.MANUAL, **Box.geometry_kwargs(ref.as_array()))
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.SUBMITTED, submitted_at=timezone.now(),
                                                      visited_frames=[0, 1])
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    assert state(page)["readOnly"] and state(page)["frame"] == 0

    # frame 0 has no boxes: the empty list does not invite drawing; there is nothing to submit
    empty = page.locator("#object-empty")
    assert empty.is_visible()
    assert "press" not in empty.inner_text().lower() and "read-only" in empty.inner_text().lower()
    assert page.locator("#btn-submit").is_disabled()
    # the banner says it is read-only, and why; so does the hint line
    banner = page.locator("#banner")
    assert banner.is_visible()
    words = banner.inner_text().lower()
    assert "read-only" in words and "submitted" in words
    assert page.locator("#hint-line").inner_text().startswith("Read-only")
    # the buttons that make boxes are off
    assert page.locator("[data-mode=draw]").is_disabled()
    assert page.locator("#btn-undo").is_disabled()
    page.keyboard.press("Control+Enter")
    assert not page.locator("#submit").is_visible()
    assert "submitted" in page.locator(".toast").inner_text()
    # the editing keys refuse, with the reason
    page.keyboard.press("b")
    assert state(page)["mode"] == "select"
    assert "submitted" in page.locator(".toast").inner_text()

    # looking goes on: the next frame shows its box, nothing is carried or changed
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1", timeout=30_000)
    assert len(state(page)["boxes"]) == 1
    assert Box.objects.filter(assignment=assignment).count() == 1
    context.close()
    assert not errors, errors


def test_submit_names_the_frames_left_empty_between_frames_with_boxes(chromium, live_server, tool_scene):
    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=3)
    assignment = crowd_assignment(task, "gaps")
    # two boxes on frames 0 and 2 (the reference's), none on frame 1: an object missed there?
    # Frame 3, after the last boxed frame, is no gap: the objects may have gone.
    for index in (0, 2):
        for r in ReferenceBox.objects.filter(frame__scene=scene, frame__index=index).order_by("id")[:2]:
            Box.objects.create(assignment=assignment, frame=r.frame, track_id=r.track_id, class_name=r.class_name,
                               source=Box.Source.MANUAL, **Box.geometry_kwargs(r.as_array()))
    assert set(Box.objects.filter(assignment=assignment).values_list("frame__index", flat=True)) == {0, 2}
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    for index in (1, 2, 3, 0):  # visit every frame through the chips (no carrying)
        page.locator(f"#frame-chips li[data-index='{index}']").click()
        page.wait_for_function(f"saneTool.state().frame === {index}", timeout=30_000)
    wait_saved(page)

    # Submit: the dialog names frame 1, offers to go there (the focus is on that), or to submit anyway
    page.keyboard.press("Control+Enter")
    warning = page.locator("#submit-warning")
    assert page.locator("#submit").is_visible() and warning.is_visible()
    text = warning.inner_text()
    assert "Frame 1 has no boxes" in text and "3" not in text.split("Go to")[0]
    assert page.evaluate("document.activeElement.dataset.frame") == "1"
    assert page.locator("#submit-confirm").inner_text() == "Submit anyway"
    assert page.locator("#submit-confirm").is_enabled()
    page.keyboard.press("Enter")  # go to frame 1
    page.wait_for_function("saneTool.state().frame === 1", timeout=30_000)
    assert not page.locator("#submit").is_visible()

    # still empty: submitting anyway is the worker's call
    page.keyboard.press("Control+Enter")
    assert warning.is_visible()
    page.locator("#submit-confirm").click()
    page.wait_for_function("!document.getElementById('done').hidden", timeout=30_000)
    assignment.refresh_from_db()
    assert assignment.status == Assignment.Status.SUBMITTED
    context.close()
    assert not errors, errors
