"""The annotation tool in headless Chromium against a live server, on a real KITTI sequence (or,
without the shared data and outside CI, a synthetic one: see conftest.tool_scene).

One worker's session: open the link, one-click a car (a real mouse click on the bird's-eye view at
the projected point), go to the next frame and find the box carried forward, move it and undo,
lose the network and close the tab with a change unsaved, come back and find it saved, reload and
find everything, submit. Measures in the browser: payload bytes per frame, time from page open to
the first rendered frame, one-click round trip; prints them as one JSON line. The screenshots go
to the test's temporary folder (``make screenshots`` points them at docs/screenshots).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.boxes import points_in_box
from sane.iou import bev_iou
from tasks.actions.frames import load_frame_points
from tasks.models import AnnotationTask, Assignment, Box
from workers.models import Worker

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

VIEWPORT = {"width": 1280, "height": 760}


def crowd_assignment(task, external_id) -> Assignment:
    """An assignment of a crowd worker (the built-in backend) on the task."""
    worker = Worker.objects.create(backend="builtin", external_id=external_id)
    return Assignment.objects.create(task=task, annotator=worker.annotator)


def simulated_click(frame, ref) -> list[float]:
    """The benchmark's click: the point in the box, above its bottom + 0.3 m, nearest its centre in BEV."""
    points = load_frame_points(frame)[:, :3].astype(np.float64)
    box = ref.as_array()
    inside = points_in_box(points, box) & (points[:, 2] > box[2] - box[5] / 2 + 0.3)
    cand = points[inside]
    return [float(v) for v in cand[np.argmin(np.hypot(*(cand[:, :2] - box[:2]).T))]]


def open_tool(context, url, errors):
    page = context.new_page()
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    # script errors fail the test; a failed request is logged by Chromium too (offline on purpose)
    page.on("console", lambda msg: errors.append(msg.text)
            if msg.type == "error" and not msg.text.startswith("Failed to load resource") else None)
    page.goto(url)
    page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
    return page


def state(page) -> dict:
    return page.evaluate("saneTool.state()")


def wait_saved(page):
    page.evaluate("saneTool.flush()")
    page.wait_for_function("saneTool.state().pending === 0 && saneTool.state().pendingEvents === 0", timeout=30_000)


def shot(page, folder, name):
    page.wait_for_timeout(150)  # let the last frame reach the screen
    page.screenshot(path=str(folder / name), scale="css")


def live_boxes(assignment) -> dict:
    return {str(b.uid): b for b in Box.objects.filter(assignment=assignment, deleted=False)}


def test_annotate_a_sequence_in_chromium(chromium, live_server, tool_scene, screenshot_dir):
    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1, gold_frames=[0])
    assignment = crowd_assignment(task, "crowd-1")
    from workers.links import annotation_path

    url = live_server.url + annotation_path(assignment)
    frame0 = scene.frames.get(index=0)
    ref0, ref1 = tool_scene.car(0), tool_scene.car(1)
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)

    # 1. open the link: the help shows on the first visit
    page = open_tool(context, url, errors)
    metrics = page.evaluate("saneTool.metrics")
    assert page.locator("#help").is_visible()
    assert page.locator("#help-keys kbd").count() >= 30  # every hotkey is listed
    shot(page, screenshot_dir, "help.png")
    page.keyboard.press("Escape")
    assert not page.locator("#help").is_visible()
    assert "C one-click" in page.locator("#hint-line").inner_text()  # the keys that matter, on screen

    # 2. one-click a car: press C, click its point where the bird's-eye view shows it
    click = simulated_click(frame0, ref0)
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", click)
    assert at["inside"]
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 1", timeout=30_000)
    first = state(page)["boxes"][0]
    assert first["source"] == "one_click" and first["frame"] == 0
    assert bev_iou(np.array(first["box"]), ref0.as_array()) >= 0.5
    cold = page.evaluate("saneTool.metrics")
    page.keyboard.press("v")
    page.keyboard.press("z")  # zoom onto the selected box
    shot(page, screenshot_dir, "one-click.png")

    # 3. next frame: the box is carried forward by the tracker, keeping its track id
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1 && saneTool.state().boxes.length === 2", timeout=60_000)
    carried = next(b for b in state(page)["boxes"] if b["frame"] == 1)
    assert carried["track_id"] == first["track_id"] and carried["source"] == "tracked"
    assert bev_iou(np.array(carried["box"]), ref1.as_array()) >= 0.5
    assert state(page)["selected"] == carried["uid"]  # the selection follows the track
    page.keyboard.press("z")
    shot(page, screenshot_dir, "next-frame.png")

    # 4. move it with the keys (one undo step); T carries it here again; undo both
    def carried_box():
        return np.array(next(b for b in state(page)["boxes"] if b["uid"] == carried["uid"])["box"])

    for _ in range(4):
        page.keyboard.press("d")
    moved = carried_box()
    assert np.linalg.norm(moved[:2] - carried["box"][:2]) == pytest.approx(0.2, abs=1e-6)
    page.keyboard.press("t")
    page.wait_for_function("(x) => Math.abs(saneTool.state().boxes.find((b) => b.frame === 1).box[0] - x) > 1e-6",
                           arg=float(moved[0]))
    np.testing.assert_allclose(carried_box(), carried["box"], atol=1e-6)  # the tracker is deterministic
    page.keyboard.press("Control+z")
    np.testing.assert_allclose(carried_box(), moved, atol=1e-9)
    page.keyboard.press("Control+z")
    np.testing.assert_allclose(carried_box(), carried["box"], atol=1e-9)
    wait_saved(page)
    np.testing.assert_allclose(live_boxes(assignment)[carried["uid"]].as_array(), carried["box"], atol=1e-6)

    # 5. the network drops, a change is made, the tab is closed: nothing is lost
    context.set_offline(True)
    page.keyboard.press("l")  # lock the carried box
    page.wait_for_function("saneTool.state().syncFailures > 0", timeout=30_000)
    assert state(page)["pending"] == 1
    assert "Offline" in page.locator("#save-status").inner_text()
    shot(page, screenshot_dir, "offline.png")
    page.close()
    assert not live_boxes(assignment)[carried["uid"]].locked
    context.set_offline(False)
    page = open_tool(context, url, errors)
    wait_saved(page)
    assert live_boxes(assignment)[carried["uid"]].locked

    # 6. reload: everything is there, as saved
    page.reload()
    page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
    shown = {b["uid"]: b for b in state(page)["boxes"]}
    stored = live_boxes(assignment)
    assert set(shown) == set(stored) and len(stored) == 2
    for uid, row in stored.items():
        np.testing.assert_allclose(shown[uid]["box"], row.as_array(), atol=1e-6)
        assert shown[uid]["locked"] == row.locked and shown[uid]["version"] == row.version
    assert state(page)["frame"] == 1  # back where the worker left off

    # the undo history came back too: the lock made in the closed tab is undone, then redone
    assert state(page)["canUndo"]
    page.keyboard.press("Control+z")
    assert not next(b for b in state(page)["boxes"] if b["uid"] == carried["uid"])["locked"]
    page.keyboard.press("Control+Shift+z")
    assert next(b for b in state(page)["boxes"] if b["uid"] == carried["uid"])["locked"]

    # 7. delete the first box and one-click the car again: a round trip on a warm frame context
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("saneTool.state().frame === 0")
    page.keyboard.press("Tab")
    assert state(page)["selected"] == first["uid"]
    page.keyboard.press("Delete")
    page.wait_for_function("saneTool.state().boxes.length === 1")
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", click)
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 2 && saneTool.metrics.oneclick_ms.length === 1",
                           timeout=30_000)
    warm = page.evaluate("saneTool.metrics")
    wait_saved(page)
    assert len(live_boxes(assignment)) == 2 and first["uid"] not in live_boxes(assignment)

    # 8. submit
    page.keyboard.press("Control+Enter")
    assert page.locator("#submit").is_visible()
    page.locator("#submit-confirm").click()
    page.wait_for_selector("#done", state="visible", timeout=30_000)
    assignment.refresh_from_db()
    assert assignment.status == Assignment.Status.SUBMITTED and assignment.submitted_at is not None
    assert sorted(assignment.visited_frames) == [0, 1]
    shot(page, screenshot_dir, "submitted.png")
    context.close()

    assert not errors, errors
    report = {
        "payload_bytes_per_frame": int(np.mean(list(metrics["payload_bytes"].values()))),
        "first_render_ms": round(metrics["first_render_ms"], 1),
        "oneclick_roundtrip_ms_cold": round(cold["oneclick_ms"][0], 1),
        "oneclick_server_ms_cold": round(cold["oneclick_server_ms"][0], 1),
        "oneclick_roundtrip_ms_warm": round(warm["oneclick_ms"][-1], 1),
        "oneclick_request_ms_warm": round(warm["oneclick_fetch_ms"][-1], 1),
        "oneclick_server_wait_ms_warm": round(warm["oneclick_wait_ms"][-1], 1) if warm["oneclick_wait_ms"] else None,
        "oneclick_server_ms_warm": round(warm["oneclick_server_ms"][-1], 1),
        "points_per_frame": int(frame0.point_count),
        "scene": "kitti-0006" if tool_scene.real else "synthetic",
    }
    print("BROWSER_METRICS " + json.dumps(report))


def _drag(page, a, b, steps=6):
    page.mouse.move(a[0], a[1])
    page.mouse.down()
    page.mouse.move(b[0], b[1], steps=steps)
    page.mouse.up()


def _box_local(box, lx, ly, lz):
    c, s = np.cos(box[6]), np.sin(box[6])
    return [box[0] + c * lx - s * ly, box[1] + s * lx + c * ly, box[2] + lz]


def test_draw_refit_drag_rotate_redo_and_settings(chromium, live_server, tool_scene):
    from tasks.actions import precompute

    scene = tool_scene.scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, "w2")
    precompute.precompute_frame(scene.frames.get(index=0).pk, precompute.model_version())
    from workers.links import annotation_path

    url = live_server.url + annotation_path(assignment)
    ref = tool_scene.car(0).as_array()
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, url, errors)
    page.keyboard.press("Escape")
    # precomputed proposals show as grey boxes; they load after the first frame renders
    page.wait_for_function("saneTool.state().proposals.length > 0", timeout=30_000)
    min_score = state(page)["proposalMinScore"]
    assert min_score > 0 and all(p["score"] >= min_score for p in state(page)["proposals"])  # walls stay hidden

    def project(view, p):
        return page.evaluate("([v, p]) => saneTool.project(v, p[0], p[1], p[2])", [view, list(map(float, p))])

    def only_box():
        boxes = [b for b in state(page)["boxes"] if b["source"] != "proposal"]
        assert len(boxes) == 1
        return np.array(boxes[0]["box"])

    # draw: B, then drag a rectangle over the car's footprint in the bird's-eye view
    c, s = abs(np.cos(ref[6])), abs(np.sin(ref[6]))
    hx, hy = (ref[3] * c + ref[4] * s) / 2, (ref[3] * s + ref[4] * c) / 2
    a = project("bev", [ref[0] - hx, ref[1] - hy, ref[2]])
    b = project("bev", [ref[0] + hx, ref[1] + hy, ref[2]])
    page.keyboard.press("b")
    _drag(page, (a["x"], a["y"]), (b["x"], b["y"]))
    page.wait_for_function("saneTool.state().boxes.length === 1")
    drawn = only_box()
    assert state(page)["boxes"][0]["source"] == "manual" and drawn[5] > 0.8  # height from the points
    # re-fit (G): the engine turns the rough rectangle into the car's box
    page.keyboard.press("v")
    page.keyboard.press("g")
    page.wait_for_function("(d) => Math.abs(saneTool.state().boxes[0].box[6] - d) > 1e-3", arg=float(drawn[6]))
    fitted = only_box()
    assert bev_iou(fitted, ref) > max(0.5, bev_iou(drawn, ref))

    # side view: drag the front edge 40 px outward; the back edge stays
    front = project("side", _box_local(fitted, fitted[3] / 2, 0, 0))
    _drag(page, (front["x"] - 2, front["y"]), (front["x"] + 40, front["y"]))
    longer = only_box()
    assert longer[3] > fitted[3] + 0.3
    back_before = _box_local(fitted, -fitted[3] / 2, 0, 0)
    back_after = _box_local(longer, -longer[3] / 2, 0, 0)
    np.testing.assert_allclose(back_after, back_before, atol=1e-6)
    # undo and redo the drag
    page.keyboard.press("Control+z")
    np.testing.assert_allclose(only_box(), fitted, atol=1e-9)
    page.keyboard.press("Control+Shift+z")
    np.testing.assert_allclose(only_box(), longer, atol=1e-9)

    # bird's-eye view: drag the round handle a quarter turn around the centre
    handle = _box_local(longer, longer[3] / 2 + 0.8, 0, 0)
    h = project("bev", handle)
    centre = project("bev", longer[:3])
    side_x, side_y = centre["x"] - (h["y"] - centre["y"]), centre["y"] + (h["x"] - centre["x"])
    _drag(page, (h["x"], h["y"]), (side_x, side_y), steps=10)
    turned = only_box()
    turn = (turned[6] - longer[6] + np.pi) % (2 * np.pi) - np.pi
    assert abs(abs(turn) - np.pi / 2) < 0.1
    np.testing.assert_allclose(turned[:6], longer[:6], atol=1e-6)  # turned in place

    # class by number, lock refuses edits, unlock
    page.keyboard.press("2")
    assert state(page)["boxes"][0]["class_name"] == "Van"
    page.keyboard.press("Control+z")
    page.keyboard.press("l")
    page.keyboard.press("w")
    assert state(page)["boxes"][0]["locked"]
    np.testing.assert_allclose(only_box(), turned, atol=1e-9)  # a locked box does not move
    page.keyboard.press("l")
    assert state(page)["boxes"][0]["class_name"] == "Car" and not state(page)["boxes"][0]["locked"]

    # proposals: click a grey box, Enter accepts it; Shift+P accepts the rest; one undo takes them back
    # the nearest one in the bird's-eye view
    proposal = next(q for q in state(page)["proposals"] if project("bev", q["box"][:3])["inside"])
    p = project("bev", proposal["box"][:3])
    page.mouse.click(p["x"], p["y"])
    assert state(page)["highlightedProposal"] == proposal["id"]
    page.keyboard.press("Enter")
    boxes = state(page)["boxes"]
    assert len(boxes) == 2 and any(b["source"] == "proposal" for b in boxes)
    shown = {q["id"] for q in state(page)["proposals"]}
    assert shown  # the other car
    page.keyboard.press("Shift+P")
    assert len(state(page)["boxes"]) == 2 + len(shown)
    assert not shown & {q["id"] for q in state(page)["proposals"]}
    page.keyboard.press("Control+z")
    assert len(state(page)["boxes"]) == 2
    page.keyboard.press("Tab")
    page.keyboard.press("Tab")
    assert state(page)["selected"]

    # settings: the point size is kept for this worker; the unlikely proposals can be shown too
    likely = len(state(page)["proposals"])
    page.keyboard.press("o")
    page.locator("#set-size").fill("4")
    page.locator("#set-unlikely").check()
    page.keyboard.press("Escape")
    assert len(state(page)["proposals"]) > likely
    assert any(p["score"] < min_score for p in state(page)["proposals"])
    wait_saved(page)
    page.wait_for_function("saneTool.state().unsavedSettings === null")
    from tasks.models import ToolSettings

    kept = ToolSettings.objects.get(annotator=assignment.annotator).data
    assert kept["point_size"] == 4 and kept["show_unlikely_proposals"] is True
    stored = live_boxes(assignment)
    assert len(stored) == 2
    for b in state(page)["boxes"]:
        np.testing.assert_allclose(stored[b["uid"]].as_array(), b["box"], atol=1e-6)

    # the undo history outlives a reload, but not a change made elsewhere (a reviewer, another
    # device): undoing then would overwrite that work
    page.reload()
    page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
    assert state(page)["canUndo"]
    moved_elsewhere = next(iter(stored.values()))
    Box.objects.filter(pk=moved_elsewhere.pk).update(x=moved_elsewhere.x + 1.0, version=moved_elsewhere.version + 1)
    page.reload()
    page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
    assert not state(page)["canUndo"] and not state(page)["canRedo"]
    page.keyboard.press("Control+z")
    shown = next(b for b in state(page)["boxes"] if b["uid"] == str(moved_elsewhere.uid))
    assert shown["box"][0] == pytest.approx(moved_elsewhere.x + 1.0)
    # a corrupt stored history is dropped, not trusted
    kept = page.evaluate("""async () => {
        const src = document.querySelector('script[type=module]').src.replace(/main[^/]*\\.js$/, 'store.js');
        const m = await import(src);
        localStorage.setItem('sane:test-history', '{"v": 1, "done": [{"label": "x", "changes": [{"uid": 1}]}]}');
        const h = new m.History(10, 'sane:test-history');
        return [h.restore(new m.BoxStore()), localStorage.getItem('sane:test-history')];
    }""")
    assert kept == [0, None]

    # a second tab of the same assignment takes over; the first one pauses
    second = open_tool(context, url, errors)
    page.wait_for_function("saneTool.state().readOnly === true")
    assert "another tab" in page.locator("#banner").inner_text()
    assert second.evaluate("saneTool.app.settings.point_size") == 4
    context.close()
    assert not errors, errors


def test_staff_annotate_by_login(chromium, live_server, tool_scene):
    from django.contrib.auth import get_user_model
    from django.test import Client

    staff = get_user_model().objects.create_user("lead", password="a-long-password-1", is_staff=True)
    task = AnnotationTask.objects.create(scene=tool_scene.scene, frame_start=0, frame_end=0)
    assignment = Assignment.objects.create(task=task, user=staff)
    login = Client()
    login.force_login(staff)
    context = chromium.new_context(viewport=VIEWPORT)
    context.add_cookies([{"name": "sessionid", "value": login.cookies["sessionid"].value, "url": live_server.url}])
    errors: list[str] = []
    page = open_tool(context, f"{live_server.url}/annotate/assignment/{assignment.pk}/", errors)
    page.keyboard.press("Escape")
    frame0 = tool_scene.scene.frames.get(index=0)
    ref = tool_scene.car(0)
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", simulated_click(frame0, ref))
    page.keyboard.down("c")  # hold C and click: one-click, then back to the select mode
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 1", timeout=30_000)
    page.keyboard.up("c")
    assert state(page)["mode"] == "select"
    wait_saved(page)  # a session write: the page handed its CSRF token to the API client
    (row,) = live_boxes(assignment).values()
    assert row.source == "one_click" and bev_iou(row.as_array(), ref.as_array()) >= 0.5
    context.close()
    assert not errors, errors
