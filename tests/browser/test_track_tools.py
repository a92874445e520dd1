"""Long carries and whole-track edits in the annotation tool (headless Chromium, live server; KITTI
sequence 0006 where the shared data is, else a synthetic street): backward carry (←, Shift+←),
carry to the end of the task (Shift+→, with where and why each track stopped), interpolation between
two keyframes (K, dashed boxes until touched or confirmed with Shift+K), and a track-wide size edit (U,
Shift+U). Each action is one undo step and reaches the database through the sync queue."""

from __future__ import annotations

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.models import AnnotationEvent, AnnotationTask, Box, ReferenceBox
from tests.browser.test_annotation_tool import (
    VIEWPORT,
    crowd_assignment,
    open_tool,
    simulated_click,
    state,
    wait_saved,
)

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


def _frames(tool_scene) -> int:
    return tool_scene.scene.frames.count()


def _open(chromium, live_server, tool_scene, start, end, worker):
    from workers.links import annotation_path

    if end >= _frames(tool_scene):
        pytest.skip(f"the scene has {_frames(tool_scene)} frames, this test needs {end + 1}")
    task = AnnotationTask.objects.create(scene=tool_scene.scene, frame_start=start, frame_end=end)
    assignment = crowd_assignment(task, worker)
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")  # the help of the first visit
    return assignment, context, page, errors


def _ref(tool_scene, index):
    first = tool_scene.car(0)
    return ReferenceBox.objects.filter(frame__scene=tool_scene.scene, frame__index=index,
                                       track_id=first.track_id).first()


def _goto(page, index):
    page.locator(f"#frame-chips li[data-index='{index}']").click()
    page.wait_for_function("(i) => saneTool.state().frame === i", arg=index, timeout=60_000)


def _one_click(page, tool_scene, index):
    """Press C and click the reference car of frame ``index`` where the bird's-eye view shows it."""
    ref = _ref(tool_scene, index)
    frame = tool_scene.scene.frames.get(index=index)
    n = len(state(page)["boxes"])
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", simulated_click(frame, ref))
    assert at["inside"]
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("(n) => saneTool.state().boxes.length === n + 1", arg=n, timeout=30_000)
    page.keyboard.press("v")
    box = next(b for b in state(page)["boxes"] if b["uid"] == state(page)["selected"])
    assert box["frame"] == index and bev_iou(np.array(box["box"]), ref.as_array()) >= 0.5
    return box


def _on(page, index, track_id=None):
    return [b for b in state(page)["boxes"] if b["frame"] == index and (track_id is None or b["track_id"] == track_id)]


def _stored(assignment) -> dict:
    return {str(b.uid): b for b in Box.objects.filter(assignment=assignment, deleted=False)}


def _check_stored(page, assignment):
    wait_saved(page)
    stored = _stored(assignment)
    shown = {b["uid"]: b for b in state(page)["boxes"]}
    assert set(stored) == set(shown)
    for uid, row in stored.items():
        np.testing.assert_allclose(row.as_array(), shown[uid]["box"], atol=1e-6)
        assert row.interpolated == shown[uid]["interpolated"]
    return stored


def test_backward_carry_with_left_arrow_and_to_the_start(chromium, live_server, tool_scene):
    assignment, context, page, errors = _open(chromium, live_server, tool_scene, 0, 3, "back-1")
    assert "Shift+→/← carry" in page.locator("#hint-line").inner_text()
    _goto(page, 3)
    first = _one_click(page, tool_scene, 3)
    track = first["track_id"]

    # ←: the box missing on frame 2 is carried back there, as → carries forward
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("saneTool.state().frame === 2 && saneTool.state().boxes.length === 2", timeout=60_000)
    (carried,) = _on(page, 2)
    assert carried["track_id"] == track and carried["source"] == "tracked"
    assert bev_iou(np.array(carried["box"]), _ref(tool_scene, 2).as_array()) >= 0.5
    assert state(page)["selected"] == carried["uid"]  # the selection follows the track
    # one undo step takes it back; redo brings it again
    page.keyboard.press("Control+z")
    assert not _on(page, 2)
    page.keyboard.press("Control+Shift+z")
    assert [b["uid"] for b in _on(page, 2)] == [carried["uid"]]
    # ← again onto a frame that has the box already: nothing more is carried
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 3")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("saneTool.state().frame === 2")
    assert len(state(page)["boxes"]) == 2

    # Shift+←: to the start of the task (frames 1 and 0), one undo step, the report says how far
    page.keyboard.press("Shift+ArrowLeft")
    page.wait_for_function("saneTool.state().carryReport !== null", timeout=60_000)
    (report,) = state(page)["carryReport"]
    assert report["track_id"] == track and report["reason"] in ("end", "left", "unsure", "out_of_range")
    assert page.locator("#carry-panel").is_visible()
    assert page.locator("#carry-report li").first.inner_text().startswith(f"{first['class_name']} #{track}")
    made = [b for b in state(page)["boxes"] if b["frame"] < 2]
    assert len(made) == report["carried"] >= 1
    for b in made:
        assert b["track_id"] == track and bev_iou(np.array(b["box"]), _ref(tool_scene, b["frame"]).as_array()) >= 0.5
    page.keyboard.press("Control+z")
    assert len(state(page)["boxes"]) == 2
    page.keyboard.press("Control+Shift+z")
    assert len(state(page)["boxes"]) == 2 + len(made)
    _check_stored(page, assignment)
    carries = AnnotationEvent.objects.filter(assignment=assignment, kind="action", data__what="carry")
    assert [e.data.get("direction") for e in carries.order_by("client_time", "pk")] == ["backward", "backward"]
    assert AnnotationEvent.objects.filter(assignment=assignment, kind="track", data__direction="backward").count() == 1
    context.close()
    assert not errors, errors


def test_carry_to_the_end_says_where_each_track_stopped(chromium, live_server, tool_scene):
    assignment, context, page, errors = _open(chromium, live_server, tool_scene, 0, 4, "end-1")
    first = _one_click(page, tool_scene, 0)
    # a second box floats in the air beside the car, holding no point: its track stops at once, and says so
    ref = _ref(tool_scene, 0)
    page.evaluate("""(box) => saneTool.app.create({frame: 0, track_id: 50, class_name: "Car", source: "manual",
                     locked: false, deleted: false, interpolated: false, box}, "draw a box")""",
                  [ref.x + 5.0, ref.y + 12.0, ref.z + 15.0, 4.0, 1.8, 1.5, 0.0])
    page.keyboard.press("Shift+ArrowRight")
    page.wait_for_function("saneTool.state().carryReport !== null", timeout=90_000)
    assert state(page)["frame"] == 0  # the worker stays where they were
    report, floating = sorted(state(page)["carryReport"], key=lambda t: t["track_id"])
    assert floating["track_id"] == 50 and floating["reason"] == "left" and floating["carried"] == 0
    assert floating["stopped_at"] == 1
    assert "#50: not carried · stopped at frame 1: only" in page.locator("#carry-report").inner_text()
    assert page.locator("#carry-report li[data-reason='left']").count() == 1
    assert report["track_id"] == first["track_id"] and report["message"]
    print("CARRY_REPORT", report)
    made = sorted((b for b in state(page)["boxes"] if b["frame"] > 0), key=lambda b: b["frame"])
    assert all(b["track_id"] == first["track_id"] for b in made)
    assert [b["frame"] for b in made] == list(range(1, 1 + report["carried"]))
    if report["reason"] == "end":
        assert report["last_frame"] == 4
    else:  # stopped early: the report says where and why
        assert report["stopped_at"] == report["last_frame"] + 1
        assert str(report["stopped_at"]) in page.locator("#carry-report").inner_text()
    assert report["carried"] >= 2, report
    for b in made:
        assert b["track_id"] == first["track_id"] and b["source"] == "tracked"
        assert bev_iou(np.array(b["box"]), _ref(tool_scene, b["frame"]).as_array()) >= 0.5
    text = page.locator("#carry-report").inner_text()
    assert f"#{first['track_id']}" in text and report["message"] in text
    # one undo step for the whole carry
    page.keyboard.press("Control+z")
    assert len(state(page)["boxes"]) == 2
    page.keyboard.press("Control+Shift+z")
    assert len(state(page)["boxes"]) == 2 + len(made)
    stored = _check_stored(page, assignment)
    assert len(stored) == 2 + len(made)
    actions = AnnotationEvent.objects.filter(assignment=assignment, kind="action", data__what="carry")
    assert actions.count() == 1 and actions.get().data["op"] == "to_end"
    # from the last frame there is nothing to carry to
    _goto(page, 4)
    page.keyboard.press("Shift+ArrowRight")
    page.wait_for_timeout(300)
    assert len(state(page)["boxes"]) == 2 + len(made)
    context.close()
    assert not errors, errors


def test_interpolation_between_two_keyframes(chromium, live_server, tool_scene):
    assignment, context, page, errors = _open(chromium, live_server, tool_scene, 0, 4, "interp-1")
    first = _one_click(page, tool_scene, 0)
    track = first["track_id"]
    # the car selected on frame 0; on frame 4 a one-click joins its track
    _goto(page, 4)
    assert state(page)["joinTrack"]["track_id"] == track
    assert f"joins {first['class_name']} #{track}" in page.locator("#hint-line").inner_text()
    second = _one_click(page, tool_scene, 4)
    assert second["track_id"] == track and state(page)["joinTrack"] is None
    # K: frames 1-3 filled, marked interpolated
    page.keyboard.press("k")
    page.wait_for_function("saneTool.state().boxes.length === 5", timeout=60_000)
    filled = sorted((b for b in state(page)["boxes"] if 0 < b["frame"] < 4), key=lambda b: b["frame"])
    assert [b["frame"] for b in filled] == [1, 2, 3]
    for b in filled:
        assert b["track_id"] == track and b["interpolated"]
        assert bev_iou(np.array(b["box"]), _ref(tool_scene, b["frame"]).as_array()) >= 0.5
    assert not any(b["interpolated"] for b in state(page)["boxes"] if b["frame"] in (0, 4))
    assert "Interpolated on frame(s) 1, 2, 3" in page.locator("#sel-interpolated").inner_text()
    stored = _check_stored(page, assignment)
    assert sum(r.interpolated for r in stored.values()) == 3
    # drawn dashed and listed as interpolated
    _goto(page, 2)
    assert "interpolated" in page.locator("#object-list").inner_text()
    assert page.evaluate("saneTool.app.viewer.boxGroup.children.some((g) => g.userData.interpolated)")
    # touching a box (a key move) makes it a keyframe: it is no longer interpolated
    page.keyboard.press("Tab")
    mid = next(b for b in _on(page, 2) if b["uid"] == state(page)["selected"])
    page.keyboard.press("d")
    (moved,) = _on(page, 2)
    assert not moved["interpolated"] and moved["uid"] == mid["uid"]
    assert not page.evaluate("saneTool.app.viewer.boxGroup.children.some((g) => g.userData.interpolated)")
    # K again from frame 0: only frame 1 lies before the new keyframe; frame 2 (the worker's) is kept
    _goto(page, 0)
    page.keyboard.press("Tab")
    page.keyboard.press("k")
    page.wait_for_function("saneTool.state().history_top.includes('0–2')", timeout=60_000)
    (kept,) = _on(page, 2)
    np.testing.assert_allclose(kept["box"], moved["box"], atol=1e-9)
    assert [b["interpolated"] for b in sorted(state(page)["boxes"], key=lambda b: b["frame"])] == \
        [False, True, False, True, False]
    # Shift+K confirms the rest of the track: one undo step, undone and redone
    page.keyboard.press("Shift+K")
    assert not any(b["interpolated"] for b in state(page)["boxes"])
    page.keyboard.press("Control+z")
    assert sum(b["interpolated"] for b in state(page)["boxes"]) == 2
    page.keyboard.press("Control+Shift+z")
    assert not any(b["interpolated"] for b in state(page)["boxes"])
    stored = _check_stored(page, assignment)
    assert len(stored) == 5 and not any(r.interpolated for r in stored.values())
    assert AnnotationEvent.objects.filter(assignment=assignment, kind="interpolate").count() == 2
    context.close()
    assert not errors, errors


def test_a_track_wide_size_edit(chromium, live_server, tool_scene):
    assignment, context, page, errors = _open(chromium, live_server, tool_scene, 0, 2, "size-1")
    _one_click(page, tool_scene, 0)
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1 && saneTool.state().boxes.length === 2", timeout=60_000)
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 2 && saneTool.state().boxes.length === 3", timeout=60_000)
    # on frame 2 the worker makes the box longer and taller
    for key in ("Shift+W", "Shift+W", "Shift+W", "Shift+W", "Shift+R", "Shift+R"):
        page.keyboard.press(key)
    sel = next(b for b in state(page)["boxes"] if b["uid"] == state(page)["selected"])
    before = {b["uid"]: b for b in state(page)["boxes"]}
    others = {tuple(np.round(b["box"][3:6], 9)) for b in before.values() if b["uid"] != sel["uid"]}
    assert len(others) == 1  # the carried boxes kept the one-click size

    # Shift+U: the size of the track's best-seen frames (from the server), for every box
    page.keyboard.press("Shift+U")
    page.wait_for_function("saneTool.state().history_top.includes('best-seen')", timeout=30_000)
    sizes = {tuple(np.round(b["box"][3:6], 6)) for b in state(page)["boxes"]}
    assert len(sizes) == 1
    page.keyboard.press("Control+z")
    for b in state(page)["boxes"]:
        np.testing.assert_allclose(b["box"], before[b["uid"]]["box"], atol=1e-9)

    # U: the frame-2 box's size for the whole track, bottoms kept, one undo step
    page.keyboard.press("u")
    for b in state(page)["boxes"]:
        old = before[b["uid"]]["box"]
        np.testing.assert_allclose(b["box"][3:6], sel["box"][3:6], atol=1e-9)
        assert b["box"][2] - b["box"][5] / 2 == pytest.approx(old[2] - old[5] / 2, abs=1e-9)
        np.testing.assert_allclose([b["box"][i] for i in (0, 1, 6)], [old[i] for i in (0, 1, 6)], atol=1e-9)
    page.keyboard.press("Control+z")
    for b in state(page)["boxes"]:
        np.testing.assert_allclose(b["box"], before[b["uid"]]["box"], atol=1e-9)  # the frame-2 edit stays
    page.keyboard.press("Control+Shift+z")
    stored = _check_stored(page, assignment)
    assert len(stored) == 3 and all(np.allclose(r.as_array()[3:6], sel["box"][3:6]) for r in stored.values())
    assert AnnotationEvent.objects.filter(assignment=assignment, kind="action", data__op="track_size").count() == 2
    assert AnnotationEvent.objects.filter(assignment=assignment, kind="track_size").count() == 1
    context.close()
    assert not errors, errors
