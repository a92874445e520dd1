"""The camera image in the annotation tool and the review page (issue 18), in headless Chromium against a
live server.

The frame: a real KITTI object frame with its image (linked from the shared data, no copy) when the data
is there (required under CI=true), else a synthetic one-camera scene (``camera_helpers.one_camera_scene``:
the "front" camera, two cars ahead, one behind, nothing above the horizon) -- fixture ``image_frame``.
Only the image click's accuracy (BEV IoU against a real label) needs the real frame and skips without it.

- (real data only) the panel shows the image and the boxes projected into it; a click on a car in the
  image (at the projected centre of a near, unoccluded reference car, computed here with sane.camera)
  makes its box through the one-click path (undoable, saved, one "click" action), close to the label;
  an edit in another view redraws the image; Y overlays the points, Shift+I hides and shows the panel;
  a screenshot in the test's folder;
- a click on the sky in the image: the one-click's reason, no box;
- the panel fits the layouts of 1024x700 to 1920x1080 (toolbar one row, hint line whole, views usable);
- a frame without an image (a synthetic scene): no panel, no image request, no console error;
- the image is asked for only after the first render; the first-render time (the first-hour test's
  measurement) with and without the image, printed as one JSON line;
- the review page shows the same panel with the frame's reference boxes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from django.core.management import call_command

from sane.camera import kitti_camera
from sane.iou import bev_iou
from tasks.models import AnnotationEvent, AnnotationTask, Box, ReferenceBox, Scene
from tests.browser.camera_helpers import ONE_CAMERA, engine_cameras, one_camera_scene, open_review_with_image
from tests.browser.test_annotation_tool import crowd_assignment, open_tool, state, wait_saved
from tests.browser.test_tool_first_hour import MEASURE, SIZES, _inside, _link
from tests.conftest import IN_CI, has_real_data

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

CAR_COLOUR = (0x4F, 0xB3, 0xFF)  # colors.js CLASS_COLORS.Car


def _labels(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        f = line.split()
        if f and f[0] == "Car":
            out.append({"truncated": float(f[1]), "occluded": int(f[2]), "bbox": [float(v) for v in f[4:8]],
                        "depth": float(f[13])})
    return out


def _near_car_frame(training: Path) -> str:
    """The frame of the nearest wholly visible, unoccluded Car (camera depth under 25 m) with an image."""
    best = None
    for label in sorted((training / "label_2").glob("*.txt")):
        if not (training / "image_2" / f"{label.stem}.png").is_file():
            continue
        for car in _labels(label):
            clear = car["occluded"] == 0 and car["truncated"] == 0 and car["depth"] < 25
            if clear and (best is None or car["depth"] < best[0]):
                best = (car["depth"], label.stem)
    if best is None:
        pytest.skip("no near unoccluded car with an image in the KITTI object sample")
    return best[1]


def _object_scene(tmp_path, kitti_object_dir, project, stem, image=True) -> Scene:
    """One KITTI object frame imported (its files linked from the shared data, no copy)."""
    from tasks.actions import annotation as act

    act.clear_context_cache()
    src = kitti_object_dir / "training"
    root = tmp_path / project / "training"
    parts = [("velodyne", ".bin"), ("calib", ".txt"), ("label_2", ".txt")] + ([("image_2", ".png")] if image else [])
    for sub, ext in parts:
        (root / sub).mkdir(parents=True)
        (root / sub / f"{stem}{ext}").symlink_to(src / sub / f"{stem}{ext}")
    call_command("import_scenes", "--project", project, str(root), verbosity=0)
    return Scene.objects.get(project__name=project)


def _synthetic_scene(tmp_path, project, image=True) -> Scene:
    """The one-camera synthetic scene (one frame) imported, with or without its image."""
    from tasks.actions import annotation as act

    act.clear_context_cache()
    path = one_camera_scene(tmp_path / project, scene_id=project, image=image)
    call_command("import_scenes", "--project", project, str(path), verbosity=0)
    return Scene.objects.get(project__name=project)


def _real_frame() -> bool:
    """Whether the panel's tests run on the real KITTI frame: when the shared data is there, and always
    under CI=true (where its absence fails the test, through ``kitti_object_dir``)."""
    return has_real_data() or IN_CI


@pytest.fixture
def kitti_image_frame(tmp_path, kitti_object_dir, media_dir):  # media_dir: the storage in a tmp folder
    stem = _near_car_frame(kitti_object_dir / "training")
    scene = _object_scene(tmp_path, kitti_object_dir, "camera", stem)
    return {"scene": scene, "stem": stem, "calib": kitti_object_dir / "training" / "calib" / f"{stem}.txt",
            "camera": "image_2", "real": True}


@pytest.fixture
def image_frame(request, tmp_path, media_dir):
    """The frame the panel's tests run on: ``kitti_image_frame`` when the real data is there (or under
    CI=true), else the synthetic one-camera scene. Keys: scene, camera (its name), real, and for the
    real frame stem and calib."""
    if _real_frame():
        return request.getfixturevalue("kitti_image_frame")
    return {"scene": _synthetic_scene(tmp_path, "camera"), "stem": "synthetic", "calib": None,
            "camera": ONE_CAMERA, "real": False}


def _camera(frame_info):
    """The engine's camera of the frame (``sane.camera.Camera``): KITTI's from the calibration file, the
    synthetic scene's from camera_helpers."""
    from sane.io.kitti import read_kitti_calib
    from tasks.models import FrameImage

    if not frame_info["real"]:
        return engine_cameras()[ONE_CAMERA]
    image = FrameImage.objects.get()
    return kitti_camera(read_kitti_calib(frame_info["calib"]), image.width, image.height)


def _reference_car(frame, cam):
    """The nearest reference Car whose projected cuboid is wholly inside the image."""
    refs = [r for r in ReferenceBox.objects.filter(frame=frame, class_name="Car")
            if cam.sees(r.as_array()[None])[0] > 0.999]
    assert refs, "no reference car inside the image"
    return min(refs, key=lambda r: float(np.hypot(r.as_array()[0], r.as_array()[1])))


def _camera_state(page) -> dict:
    return page.evaluate("saneTool.camera()")


def _colour_pixels(page, rgb, tol=40) -> int:
    """Pixels of the camera canvas within tol of a colour."""
    return page.evaluate("""([c, tol]) => {
        const cv = document.getElementById('camera-canvas');
        const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) {
          if (Math.abs(d[i] - c[0]) + Math.abs(d[i + 1] - c[1]) + Math.abs(d[i + 2] - c[2]) <= tol) n++;
        }
        return n; }""", [list(rgb), tol])


def _canvas_hash(page) -> int:
    return page.evaluate("""() => {
        const cv = document.getElementById('camera-canvas');
        const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
        let h = 0;
        for (let i = 0; i < d.length; i += 7) h = (h * 31 + d[i]) >>> 0;
        return h; }""")


def _wait_image(page):
    page.wait_for_function("saneTool.camera().shown && saneTool.camera().imageWidth > 0", timeout=30_000)


# --- (a) a real frame with its image: boxes drawn, a click in the image boxes the car ---------------


def test_image_click_boxes_the_car(chromium, live_server, kitti_image_frame, screenshot_dir):
    scene = kitti_image_frame["scene"]
    frame = scene.frames.get(index=0)
    cam = _camera(kitti_image_frame)
    ref = _reference_car(frame, cam)
    (u, v), depth = (x[0] for x in cam.project_points(ref.as_array()[None, :3]))
    assert depth > 1 and 0 <= u < cam.width and 0 <= v < cam.height
    assignment = crowd_assignment(AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0), "camera-1")
    errors: list[str] = []
    context = chromium.new_context(viewport={"width": 1280, "height": 760})
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")  # the help of the first visit
    _wait_image(page)
    cs = _camera_state(page)
    assert cs["camera"] == "image_2" and cs["cameras"] == ["image_2"] and cs["drawnBoxes"] == 0
    assert page.locator("#camera-canvas").is_visible() and not page.locator("#camera-select").is_visible()
    assert "Y" in page.locator("#camera-bar").inner_text() and "⇧I" in page.locator("#camera-bar").inner_text()
    blue_before = _colour_pixels(page, CAR_COLOUR)

    # a click on the car in the image: the one-click path (a box of class Car, selected, saved)
    at = page.evaluate("([u, v]) => saneTool.imageToClient(u, v)", [float(u), float(v)])
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 1", timeout=60_000)
    (box,) = state(page)["boxes"]
    assert box["source"] == "one_click" and box["class_name"] == "Car" and state(page)["selected"] == box["uid"]
    iou = bev_iou(np.array(box["box"]), ref.as_array())
    print("image click:", json.dumps({"frame": kitti_image_frame["stem"], "depth_m": round(float(depth), 2),
                                      "pixel": [round(float(u), 1), round(float(v), 1)],
                                      "bev_iou": round(float(iou), 3)}))
    assert iou >= 0.7, (box["box"], ref.as_array().tolist())
    assert _camera_state(page)["drawnBoxes"] == 1
    wait_saved(page)
    (row,) = Box.objects.filter(assignment=assignment, deleted=False)
    assert str(row.uid) == box["uid"] and row.source == "one_click"
    clicks = AnnotationEvent.objects.filter(assignment=assignment, kind="action", data__what="click")
    assert [e.data.get("camera") for e in clicks] == ["image_2"]

    # deselected, the box is drawn in the Car colour; moved with a key, the image redraws at once
    page.keyboard.press("Escape")
    assert _colour_pixels(page, CAR_COLOUR) > blue_before + 40
    page.keyboard.press("Tab")
    before = _canvas_hash(page)
    for _ in range(6):
        page.keyboard.press("a")
    assert _canvas_hash(page) != before
    # undo takes the moves back, then the box (the image follows); redo brings it again
    page.keyboard.press("Control+z")
    page.keyboard.press("Control+z")
    page.wait_for_function("saneTool.state().boxes.length === 0")
    assert _camera_state(page)["drawnBoxes"] == 0
    page.keyboard.press("Control+Shift+z")
    page.wait_for_function("saneTool.state().boxes.length === 1")
    assert _camera_state(page)["drawnBoxes"] == 1

    # Y: the points over the image, coloured by depth; Shift+I hides the image, and shows it again
    page.keyboard.press("y")
    assert _camera_state(page)["drawnPoints"] > 1000
    page.wait_for_timeout(150)
    page.screenshot(path=str(screenshot_dir / "camera-panel.png"), scale="css")
    page.locator("#camera").screenshot(path=str(screenshot_dir / "camera-panel-only.png"))
    print("camera screenshots:", screenshot_dir / "camera-panel.png", screenshot_dir / "camera-panel-only.png")
    page.keyboard.press("y")
    assert _camera_state(page)["drawnPoints"] == 0
    page.keyboard.press("Shift+I")
    assert _camera_state(page)["collapsed"] and not page.locator("#camera-canvas").is_visible()
    assert page.locator("#camera-bar").is_visible()  # the bar stays: its button shows the image again
    page.keyboard.press("Shift+I")
    assert not _camera_state(page)["collapsed"] and page.locator("#camera-canvas").is_visible()

    # the keys are in the help
    page.keyboard.press("?")
    help_text = page.locator("#help-keys").inner_text()
    assert "camera image" in help_text and "Shift+I" in help_text
    page.keyboard.press("Escape")
    context.close()
    assert not errors, errors


def test_an_image_click_on_nothing_says_why(chromium, live_server, image_frame):
    """A click on the sky: the one-click's reason, no box, nothing to undo."""
    scene = image_frame["scene"]
    assignment = crowd_assignment(AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0), "camera-2")
    errors: list[str] = []
    context = chromium.new_context(viewport={"width": 1280, "height": 760})
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    _wait_image(page)
    assert _camera_state(page)["camera"] == image_frame["camera"]
    # the top left corner: sky, no point of the LiDAR there (KITTI's frame; the synthetic one has none
    # above the horizon)
    at = page.evaluate("saneTool.imageToClient(6, 4)")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_selector(".toast", timeout=30_000)
    assert "One-click:" in page.locator(".toast").last.inner_text()
    assert not state(page)["boxes"] and not state(page)["canUndo"]
    context.close()
    assert not errors, errors


# --- layouts with the panel -------------------------------------------------------------------------


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_panel_fits_the_layouts(chromium, live_server, image_frame, size):
    width, height = size
    task = AnnotationTask.objects.create(scene=image_frame["scene"], frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, f"camera-layout-{width}")
    errors: list[str] = []
    context = chromium.new_context(viewport={"width": width, "height": height})
    page = open_tool(context, _link(live_server, assignment), errors)
    assert _inside(page, "#help-close")
    page.keyboard.press("Escape")
    _wait_image(page)
    cam = page.locator("#camera").bounding_box()
    views = page.locator("#views").bounding_box()
    assert cam["y"] + cam["height"] <= height + 0.5 and cam["width"] >= 0.95 * views["width"], (cam, views)
    assert views["height"] >= 0.5 * (height - 52), (views, cam)  # the point-cloud views keep most of the height
    assert cam["height"] >= 90
    for sel in ("#btn-camera-points", "#btn-camera-hide"):
        assert _inside(page, sel), (size, sel)
    assert page.locator(".topbar").bounding_box()["height"] <= 52
    hint = page.evaluate("""(() => {
        const el = document.getElementById('hint-line'), r = el.getBoundingClientRect();
        return {cut: el.scrollHeight > el.clientHeight + 1 || el.scrollWidth > el.clientWidth + 1,
                bottom: r.bottom}; })()""")
    assert not hint["cut"] and hint["bottom"] <= cam["y"] + 0.5, hint
    fit = _camera_state(page)["fit"]
    assert fit["s"] > 0.1  # the image is drawn at a readable scale
    context.close()
    assert not errors, errors


# --- (b) a frame without an image -------------------------------------------------------------------


def test_no_image_no_panel(chromium, live_server, media_dir):
    call_command("import_scenes", "--project", "synthetic", "--synthetic", "1", "--synthetic-frames", "2",
                 verbosity=0)
    scene = Scene.objects.get()
    assignment = crowd_assignment(AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1), "no-image")
    errors: list[str] = []
    context = chromium.new_context(viewport={"width": 1280, "height": 760})
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    assert not page.locator("#camera").is_visible()
    page.keyboard.press("y")  # says there is no image; no error
    assert "no camera image" in page.locator(".toast").last.inner_text()
    page.keyboard.press("ArrowRight")
    page.wait_for_function("saneTool.state().frame === 1", timeout=60_000)
    page.wait_for_timeout(300)
    assert not page.locator("#camera").is_visible()
    assert _camera_state(page)["requests"] == 0
    images = "performance.getEntriesByType('resource').filter((e) => e.name.includes('/images/')).length"
    assert page.evaluate(images) == 0
    context.close()
    assert not errors, errors


# --- (c) the image loads after the first render -----------------------------------------------------

IMAGE_TIMING = """() => {
  const fr = saneTool.metrics.first_render_ms;
  const img = performance.getEntriesByType('resource').filter((e) => e.name.includes('/images/'));
  return { first_render_ms: fr, image_requests: img.length, image_start_ms: img.length ? img[0].startTime : null,
           image_end_ms: img.length ? img[0].responseEnd : null, image_bytes: img.length ? img[0].transferSize : null,
           image_url: img.length ? img[0].name : null };
}"""


def test_image_loads_after_the_first_render(chromium, live_server, request, tmp_path, media_dir):
    """The same frame with and without its image (the real KITTI frame, else the synthetic one)."""
    if _real_frame():
        kitti_object_dir = request.getfixturevalue("kitti_object_dir")  # fails under CI without the data
        stem = _near_car_frame(kitti_object_dir / "training")
        with_image = _object_scene(tmp_path, kitti_object_dir, "with-image", stem)
        without = _object_scene(tmp_path, kitti_object_dir, "without-image", stem, image=False)
    else:
        with_image = _synthetic_scene(tmp_path, "with-image")
        without = _synthetic_scene(tmp_path, "without-image", image=False)
    tasks = {name: AnnotationTask.objects.create(scene=s, frame_start=0, frame_end=0)
             for name, s in (("on", with_image), ("off", without))}
    links = {name: _link(live_server, crowd_assignment(task, name)) for name, task in tasks.items()}
    runs = {"on": [], "off": []}
    for name in ["on", "off"] * 3:
        context = chromium.new_context(viewport={"width": 1440, "height": 900})  # a fresh cache each time
        errors: list[str] = []
        page = open_tool(context, links[name], errors)
        if name == "on":
            page.wait_for_function("saneTool.camera().imageWidth > 0", timeout=30_000)
        else:
            page.wait_for_timeout(500)
        timing = page.evaluate(IMAGE_TIMING)
        runs[name].append({**page.evaluate(MEASURE), **timing})
        context.close()
        assert not errors, errors
    for r in runs["on"]:
        assert r["image_requests"] == 1 and r["image_start_ms"] >= r["first_render_ms"], r
        assert "width=" in r["image_url"], r  # a downscaled copy, as wide as the panel needs
    assert all(r["image_requests"] == 0 for r in runs["off"]), runs["off"]
    # the bytes before the first render are the same with and without the image (nothing of it comes first)
    assert abs(runs["on"][0]["bytes"] - runs["off"][0]["bytes"]) < 20_000, (runs["on"][0], runs["off"][0])
    print("first_render_camera:", json.dumps({
        name: {"first_render_ms": sorted(round(r["first_render_ms"]) for r in rs), "bytes": rs[0]["bytes"],
               "image_after_first_render_ms": [round(r["image_start_ms"] - r["first_render_ms"])
                                               for r in rs if r["image_start_ms"]],
               "image_bytes": rs[0]["image_bytes"]} for name, rs in runs.items()}))


# --- the review page --------------------------------------------------------------------------------


def test_review_page_shows_the_image_with_the_boxes(chromium, live_server, image_frame, admin_user, client):

    scene = image_frame["scene"]
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0, gold_frames=[0])
    cam = _camera(image_frame)
    frame = scene.frames.get(index=0)
    refs = list(ReferenceBox.objects.filter(frame=frame))
    seen = sum(cam.sees(r.as_array()[None])[0] > 0 for r in refs)
    assert seen >= 1
    if not image_frame["real"]:  # the synthetic frame: the two cars ahead, not the one behind
        assert (len(refs), seen) == (3, 2), (len(refs), seen)
    context, page, errors = open_review_with_image(chromium, live_server, client, admin_user, task)
    info = page.evaluate("saneReview.camera()")
    assert info["camera"] == image_frame["camera"] and info["drawnBoxes"] == seen, info
    page.locator("#show-reference").uncheck()  # the legend's boxes hide them in the image too
    assert page.evaluate("saneReview.camera()")["drawnBoxes"] == 0
    context.close()
    assert not errors, errors
