"""A sequence without ego poses in the annotation tool (headless Chromium, live server): the synthetic
5-frame street with its poses stripped, and the first frames of the real aiMotive sequence (which has
none) when the shared data is there. The tool says that boxes are carried in the sensor frame (the
sidebar's note, and the carry's report), and the boxes carried to the end land on their objects."""

from __future__ import annotations

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.actions import annotation as act
from tasks.models import AnnotationTask, ReferenceBox
from tests.browser.test_annotation_tool import VIEWPORT, crowd_assignment, open_tool, state, wait_saved
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.poseless import FRAMES, SOURCES, carry_tracks, import_poseless

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


@pytest.fixture(params=SOURCES)
def poseless(request, media_dir):  # noqa: F811
    act.clear_context_cache()
    return import_poseless("poseless", request.param)


def test_a_pose_less_sequence_is_carried_in_the_sensor_frame_and_says_so(chromium, live_server, poseless):
    from workers.links import annotation_path

    task = AnnotationTask.objects.create(scene=poseless, frame_start=0, frame_end=FRAMES - 1)
    assignment = crowd_assignment(task, "poseless-1")
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")  # the help of the first visit
    note = page.locator("#pose-note")
    assert note.count() == 1 and note.is_visible(), "the sidebar does not say that the scene has no ego poses"
    assert "No ego poses" in note.inner_text() and "sensor frame" in note.inner_text()
    assert state(page)["motionFrame"] == "sensor"

    # the worker's boxes on frame 0 (the reference boxes of the best-seen vehicles, drawn as by hand)
    refs = carry_tracks(poseless)
    assert refs
    for k, ref in enumerate(refs):
        page.evaluate("""(b) => saneTool.app.create({frame: 0, track_id: b.track, class_name: b.cls, source: "manual",
                         locked: false, deleted: false, interpolated: false, box: b.box}, "draw a box")""",
                      {"track": 20 + k, "cls": ref.class_name, "box": ref.as_array().tolist()})
    by_track = {20 + k: ref.track_id for k, ref in enumerate(refs)}

    # Shift+→: every box carried to the end of the task, in the sensor frame, and the report says so
    page.keyboard.press("Shift+ArrowRight")
    page.wait_for_function("saneTool.state().carryReport !== null", timeout=120_000)
    carry_note = page.locator("#carry-note").inner_text()
    print("CARRY_NOTE", carry_note, state(page)["carryReport"])
    assert "no ego poses: carried in the sensor frame" in carry_note
    report = state(page)["carryReport"]
    assert sum(t["reason"] == "end" and t["carried"] == FRAMES - 1 for t in report) >= len(refs) - 1, report
    made = [b for b in state(page)["boxes"] if b["frame"] > 0]
    assert len(made) == sum(t["carried"] for t in report) >= FRAMES - 1
    for b in made:  # each carried box lands on its object
        ref = ReferenceBox.objects.get(frame__scene=poseless, frame__index=b["frame"], track_id=by_track[b["track_id"]])
        assert b["source"] == "tracked" and bev_iou(np.array(b["box"]), ref.as_array()) >= 0.5, (b, ref)
    wait_saved(page)
    assert note.is_visible()  # the note stays
    context.close()
    assert not errors, errors
