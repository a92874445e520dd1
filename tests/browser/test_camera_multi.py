"""Several cameras per frame (issue 18), in headless Chromium against a live server, on a synthetic JSON
scene (``camera_helpers.two_camera_scene``: a car ahead, a car behind, a "front" and a "back" camera,
each image of one colour):

- the annotation tool shows the camera that sees the selected box (selected by the API hook and by Tab),
  the selector lists both cameras and a manual choice holds until the selection changes; the canvas
  shows that camera's image (its colour) and the boxes it sees only;
- the review page draws every worker's boxes and the consensus in the image (per kind, as many as the
  engine's ``Camera.sees`` says the camera sees), switches camera with the selected consensus box, and
  the legend's ticks (workers' boxes, consensus) take their boxes out of the image and back.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from django.core.management import call_command

from tasks.models import AnnotationTask, Assignment, Box, ReferenceBox, Scene
from tests.browser.camera_helpers import FILLS, engine_cameras, open_review_with_image, side_of, two_camera_scene
from tests.browser.test_annotation_tool import crowd_assignment, open_tool, state
from tests.browser.test_camera_panel import _camera_state, _colour_pixels, _wait_image
from tests.browser.test_tool_first_hour import _link

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


@pytest.fixture
def two_camera(tmp_path, media_dir) -> Scene:  # media_dir: the storage in a tmp folder
    from tasks.actions import annotation as act

    act.clear_context_cache()
    call_command("import_scenes", "--project", "two-cameras", str(two_camera_scene(tmp_path / "scene")), verbosity=0)
    return Scene.objects.get(project__name="two-cameras")


def _image_share(page, side) -> float:
    """The share of the canvas's pixels in the colour of ``side``'s image."""
    n = _colour_pixels(page, FILLS[side], tol=60)
    size = page.evaluate("(() => { const c = document.getElementById('camera-canvas'); return c.width * c.height; })()")
    return n / size


def _wait_camera(page, name):
    page.wait_for_function("(n) => { const c = saneTool.camera(); return c.camera === n && c.imageWidth > 0; }",
                           arg=name, timeout=30_000)


def _shows(page, side, boxes: int):
    """The panel shows ``side``'s camera and image, with ``boxes`` boxes drawn."""
    _wait_camera(page, side)
    cs = _camera_state(page)
    assert cs["camera"] == side and cs["drawnBoxes"] == boxes, cs
    assert page.locator("#camera").get_attribute("data-camera") == side
    other = "back" if side == "front" else "front"
    share, wrong = _image_share(page, side), _image_share(page, other)
    assert share > 0.3 and wrong < 0.01, (side, share, wrong)


def test_the_panel_shows_the_camera_that_sees_the_selected_box(chromium, live_server, two_camera):
    scene = two_camera
    cams = engine_cameras()
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    assignment = crowd_assignment(task, "two-cameras")
    uids: dict = {}  # (frame index, side) -> uid
    for ref in ReferenceBox.objects.filter(frame__scene=scene).select_related("frame"):
        box = ref.as_array()
        side = side_of(box)
        # each camera sees its own car, wholly, and not the other one
        assert cams[side].sees(box[None])[0] > 0.999
        assert cams["back" if side == "front" else "front"].sees(box[None])[0] == 0
        row = Box.objects.create(assignment=assignment, frame=ref.frame, track_id=ref.track_id, class_name="Car",
                                 source=Box.Source.MANUAL, **Box.geometry_kwargs(box))
        uids[(ref.frame.index, side)] = str(row.uid)
    assert len(uids) == 4
    side_of_uid = {uid: side for (_, side), uid in uids.items()}

    errors: list[str] = []
    context = chromium.new_context(viewport={"width": 1280, "height": 800})
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")  # the help of the first visit
    _wait_image(page)
    page.wait_for_function("saneTool.state().boxes.length === 4", timeout=30_000)
    cs = _camera_state(page)
    # the cameras as the API lists them (by name); nothing selected: the first one, which sees its car only
    assert sorted(cs["cameras"]) == ["back", "front"] and state(page)["selected"] is None
    _shows(page, cs["cameras"][0], 1)
    # the selector is there, with both cameras
    select = page.locator("#camera-select")
    assert select.is_visible()
    assert select.locator("option").all_inner_texts() == cs["cameras"]

    # selecting the car behind shows "back", the car ahead "front" (the selector follows)
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(0, "back")])
    _shows(page, "back", 1)
    assert select.input_value() == "back"
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(0, "front")])
    _shows(page, "front", 1)
    assert select.input_value() == "front"
    # Tab (the worker's way) selects the next box: the camera follows it, both ways round
    seen = set()
    for _ in range(2):
        page.keyboard.press("Tab")
        side = side_of_uid[state(page)["selected"]]
        _shows(page, side, 1)
        seen.add(side)
    assert seen == {"front", "back"}

    # a manual choice: the other camera, while the box stays selected; it holds through an edit of the box
    selected = state(page)["selected"]
    other = "back" if side_of_uid[selected] == "front" else "front"
    select.select_option(other)
    _shows(page, other, 1)  # the other car, not the selected one (that camera does not see it)
    assert state(page)["selected"] == selected
    before = next(b["box"] for b in state(page)["boxes"] if b["uid"] == selected)
    page.keyboard.press("a")  # moves the selected box: a redraw, the worker's camera stays
    page.wait_for_function("([uid, box]) => JSON.stringify(saneTool.state().boxes.find((b) => b.uid === uid).box)"
                           " !== JSON.stringify(box)", arg=[selected, before], timeout=10_000)
    assert _camera_state(page)["camera"] == other
    # ... until the selection changes: then the camera that sees the new one again
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(0, other)])
    _shows(page, other, 1)
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(0, side_of_uid[selected])])
    _shows(page, side_of_uid[selected], 1)

    # the next frame: the selection there picks its camera too, its own image loads
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1", timeout=60_000)
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(1, "back")])
    _shows(page, "back", 1)
    page.evaluate("(uid) => saneTool.app.select(uid)", uids[(1, "front")])
    _shows(page, "front", 1)
    images = page.evaluate("performance.getEntriesByType('resource').map((e) => e.name)"
                           ".filter((n) => n.includes('/images/'))")
    assert all(any(f"/frames/1/images/{name}/" in n for n in images) for name in ("front", "back")), images
    context.close()
    assert not errors, errors


# --- the review page ------------------------------------------------------------------------------

T0 = dt.datetime(2026, 1, 5, 9, 0, tzinfo=dt.UTC)
# three workers: the first two box both cars, the third only the one ahead
WORKERS = [("ana", ("front", "back")), ("ben", ("front", "back")), ("cai", ("front",))]


@pytest.fixture
def reviewed_two_camera(two_camera):
    from tasks.actions.qa import run_task_qa
    from tasks.models import QAReport
    from workers.models import Worker

    scene = two_camera
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1, assignments_wanted=len(WORKERS),
                                         status=AnnotationTask.Status.PUBLISHED)
    rng = np.random.default_rng(28)
    refs = list(ReferenceBox.objects.filter(frame__scene=scene).select_related("frame"))
    boxes: dict = {}  # assignment pk (str) -> [(frame index, side, box)]
    for name, sides in WORKERS:
        worker = Worker.objects.create(external_id=name, display_name=name)
        a = Assignment.objects.create(task=task, annotator=worker.annotator, status=Assignment.Status.SUBMITTED,
                                      tool_config="all", submitted_at=T0)
        for ref in refs:
            box = ref.as_array()
            if side_of(box) not in sides:
                continue
            box = box + np.r_[rng.normal(0, 0.08, 2), 0, rng.normal(0, 0.05, 3), rng.normal(0, 0.02)]
            Box.objects.create(assignment=a, frame=ref.frame, track_id=ref.track_id, class_name="Car",
                               source=Box.Source.MANUAL, **Box.geometry_kwargs(box))
            boxes.setdefault(str(a.pk), []).append((ref.frame.index, side_of(box), box))
    run_task_qa(task.pk)
    report = QAReport.objects.get(task=task)
    return {"task": task, "report": report, "boxes": boxes}


def _review_camera(page) -> dict:
    return page.evaluate("saneReview.camera()")


def _kinds(info) -> dict:
    """Drawn boxes per kind: {"workers": n, "consensus": n, ...} and per worker {"worker:<pk>": n}."""
    kinds = dict(info["drawnKinds"])
    kinds["workers"] = sum(v for k, v in kinds.items() if k.startswith("worker:"))
    return kinds


def test_review_draws_workers_and_consensus_boxes_in_the_image(chromium, live_server, reviewed_two_camera,
                                                                admin_user, client):
    task, report, boxes = reviewed_two_camera["task"], reviewed_two_camera["report"], reviewed_two_camera["boxes"]
    cams = engine_cameras()
    consensus = list(report.boxes.filter(frame__index=0).order_by("cluster"))
    assert len(consensus) == 2, [c.as_array() for c in consensus]
    by_side = {side_of(c.as_array()): c for c in consensus}
    assert set(by_side) == {"front", "back"}

    def expected(side):  # what the engine says the camera sees on frame 0
        cam = cams[side]
        workers = {f"worker:{a}": sum(1 for f, _, b in items if f == 0 and cam.sees(b[None])[0] > 0)
                   for a, items in boxes.items()}
        seen = sum(1 for c in consensus if cam.sees(c.as_array()[None])[0] > 0)
        return {k: v for k, v in workers.items() if v}, seen

    context, page, errors = open_review_with_image(chromium, live_server, client, admin_user, task)
    select = page.locator("#review-camera-select")
    names = select.locator("option").all_inner_texts()
    assert select.is_visible() and sorted(names) == ["back", "front"]

    def check(side):
        page.wait_for_function("(n) => saneReview.camera().camera === n", arg=side, timeout=10_000)
        info = _review_camera(page)
        workers, seen = expected(side)
        kinds = _kinds(info)
        assert {k: v for k, v in kinds.items() if k.startswith("worker:")} == workers, (side, info)
        assert kinds.get("consensus", 0) == seen == 1, (side, info)
        assert info["drawnBoxes"] == kinds["workers"] + seen, info  # no reference: not a gold frame
        return kinds

    # nothing selected: the first camera listed
    check(names[0])
    # the consensus box behind selected: the back camera, with the two workers who boxed that car
    page.evaluate("(id) => saneReview.select(id)", by_side["back"].pk)
    assert check("back")["workers"] == 2
    # the consensus box ahead: the front camera, with every worker's box of the car ahead (3 workers)
    page.evaluate("(id) => saneReview.select(id)", by_side["front"].pk)
    kinds = check("front")
    assert kinds["workers"] == 3 and len([k for k in kinds if k.startswith("worker:")]) == 3
    # the selector picks another camera (the selection stays)
    select.select_option("back")
    check("back")
    select.select_option("front")
    check("front")

    # the legend's ticks: without the workers' boxes only the consensus is in the image, then nothing
    page.locator("#show-workers").uncheck()
    info = _review_camera(page)
    assert _kinds(info)["workers"] == 0 and info["drawnBoxes"] == _kinds(info)["consensus"] == 1, info
    page.locator("#show-consensus").uncheck()
    assert _review_camera(page)["drawnBoxes"] == 0
    # ticked again: the workers' boxes come back (without the consensus)
    page.locator("#show-workers").check()
    info = _review_camera(page)
    assert _kinds(info)["workers"] == 3 and "consensus" not in info["drawnKinds"], info
    page.locator("#show-consensus").check()
    assert _review_camera(page)["drawnBoxes"] == 4
    context.close()
    assert not errors, errors
