"""Camera images of a frame on the platform: stored at import (all or nothing), served to the assignment's
link only (whole, or downscaled to a cached JPEG), listed in the assignment and the review frame data,
shown in the admin, and written back by the exports."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from django.core.cache import cache
from django.core.files.storage import default_storage
from django.core.management import CommandError, call_command
from django.urls import reverse
from PIL import Image
from rest_framework.test import APIClient

from sane.errors import InputError
from sane.io import read_json_scene, read_kitti_calib, read_kitti_object_labels
from sane.scene import FrameImage as EngineFrameImage
from tasks.actions import image_import, images
from tasks.actions.importing import import_engine_scene, load_for_import
from tasks.export import export_project
from tasks.models import AnnotationTask, ConsensusBox, Frame, FrameImage, Project, QAReport, Scene
from tests.platform.fixtures import media_dir, stored_files  # noqa: F401
from tests.platform.image_scenes import (
    CAM_FROM_LIDAR,
    HEIGHT,
    PROJECTION,
    WIDTH,
    edit_image_entry,
    image_bytes,
    json_scene,
)
from tests.platform.test_api import api, make_assignment, worker_client

pytestmark = pytest.mark.django_db


def _import(path) -> Scene:
    call_command("import_scenes", "--project", "p", str(path), verbosity=0)
    return Scene.objects.get()


@pytest.fixture
def cam_scene(tmp_path, media_dir):
    path = json_scene(tmp_path / "scene")
    return _import(path), path


def _nothing_stored(media_dir):
    assert Scene.objects.count() == 0 and Frame.objects.count() == 0 and FrameImage.objects.count() == 0
    assert stored_files(media_dir) == []


# --- import ---------------------------------------------------------------------------------------

def test_import_stores_each_image_as_read(cam_scene, media_dir):
    scene, path = cam_scene
    rows = list(FrameImage.objects.filter(frame__scene=scene).order_by("frame__index"))
    assert len(rows) == 2
    for k, row in enumerate(rows):
        assert row.camera == "CAM_FRONT" and (row.width, row.height) == (WIDTH, HEIGHT)
        assert row.content_type == "image/png" and row.projection == PROJECTION and row.cam_from_lidar == CAM_FROM_LIDAR
        assert row.file.name == f"images/scene-{scene.pk}/{k:06d}_CAM_FRONT.png"
        with default_storage.open(row.file.name, "rb") as fh:
            data = fh.read()
        assert data == (path.parent / "images" / f"{k:06d}.png").read_bytes() and row.byte_size == len(data)
    # the same scene again is a no-op: no second scene, no new rows or files
    before = sorted(stored_files(media_dir))
    call_command("import_scenes", "--project", "p", str(path), verbosity=0)
    assert Scene.objects.count() == 1 and FrameImage.objects.count() == 2 and sorted(stored_files(media_dir)) == before


def test_images_join_a_scene_imported_before_it_had_them(tmp_path, media_dir, capsys):
    path = json_scene(tmp_path / "scene")
    doc = json.loads(path.read_text())
    with_images = json.dumps(doc)
    for frame in doc["frames"]:
        frame.pop("images")
    path.write_text(json.dumps(doc))
    scene = _import(path)
    assert FrameImage.objects.count() == 0
    path.write_text(with_images)  # the same points, now with their camera images
    call_command("import_scenes", "--project", "p", str(path), verbosity=0)
    assert "2 camera image(s) added" in capsys.readouterr().out
    assert Scene.objects.get() == scene and FrameImage.objects.filter(frame__scene=scene).count() == 2
    before = sorted(stored_files(media_dir))
    call_command("import_scenes", "--project", "p", str(path), verbosity=0)  # nothing new: no change
    assert "(no change)" in capsys.readouterr().out
    assert FrameImage.objects.count() == 2 and sorted(stored_files(media_dir)) == before


def test_a_broken_image_added_to_a_known_scene_stores_nothing(tmp_path, media_dir):
    path = json_scene(tmp_path / "scene")
    doc = json.loads(path.read_text())
    with_images = json.dumps(doc)
    for frame in doc["frames"]:
        frame.pop("images")
    path.write_text(json.dumps(doc))
    _import(path)
    before = sorted(stored_files(media_dir))
    path.write_text(with_images)
    image = tmp_path / "scene" / "images" / "000001.png"
    image.write_bytes(image.read_bytes()[:-40])  # truncated
    with pytest.raises(CommandError, match="000001.png"):
        call_command("import_scenes", "--project", "p", str(path), verbosity=0)
    assert FrameImage.objects.count() == 0 and sorted(stored_files(media_dir)) == before


def test_a_jpeg_scene_is_stored_as_jpeg(tmp_path, media_dir):
    _import(json_scene(tmp_path / "scene", frames=1, fmt="JPEG"))
    row = FrameImage.objects.get()
    assert row.content_type == "image/jpeg" and row.file.name.endswith("_CAM_FRONT.jpg")


def _truncate(path):
    image = path.parent / "images" / "000001.png"
    image.write_bytes(image.read_bytes()[:-2000])


def _outside(path):
    (path.parent.parent / "outside.png").write_bytes(image_bytes())
    edit_image_entry(path, file="../outside.png")


BROKEN = {
    "truncated": (_truncate, "000001.png"),
    "wrong size": (lambda p: edit_image_entry(p, width=WIDTH + 10), "expects"),
    "missing file": (lambda p: edit_image_entry(p, file="images/nope.png"), "missing image file"),
    "leaves the folder": (_outside, "leaves the scene's folder"),
    "absolute path": (lambda p: edit_image_entry(p, file=str(p.parent / "images" / "000000.png")),
                      "leaves the scene's folder"),
    "not an image": (lambda p: (p.parent / "images" / "000001.png").write_bytes(b"GIF89a not really"),
                     "not a readable PNG/JPEG"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_image_stops_the_import_and_stores_nothing(case, tmp_path, media_dir):
    path = json_scene(tmp_path / "scene")
    spoil, reason = BROKEN[case]
    spoil(path)
    with pytest.raises(CommandError, match=reason):
        call_command("import_scenes", "--project", "p", str(path), verbosity=0)
    _nothing_stored(media_dir)


def test_the_import_checks_images_again_whoever_read_the_scene(tmp_path, media_dir):
    project = Project.objects.create(name="p")
    path = json_scene(tmp_path / "scene")
    elsewhere = tmp_path / "elsewhere.png"
    elsewhere.write_bytes(image_bytes())
    (scene,) = load_for_import(path)
    camera = scene.frames[1].images[0].camera
    scene.frames[1].images = [EngineFrameImage(camera, str(elsewhere))]
    with pytest.raises(InputError, match="outside the scene's folder"):
        import_engine_scene(project, scene)
    (scene,) = load_for_import(path)
    scene.frames[0].images.append(scene.frames[0].images[0])
    with pytest.raises(InputError, match="two images"):
        import_engine_scene(project, scene)
    _nothing_stored(media_dir)


def test_a_failure_while_storing_removes_the_images_already_stored(tmp_path, media_dir, monkeypatch):
    project = Project.objects.create(name="p")
    (scene,) = load_for_import(json_scene(tmp_path / "scene", frames=3))
    real = image_import._sha256
    monkeypatch.setattr(image_import, "_sha256",
                        lambda p: ("0" * 64, 1) if p.endswith("000002.png") else real(p))  # "changed" later
    with pytest.raises(InputError, match="changed while the scene was imported"):
        import_engine_scene(project, scene)
    _nothing_stored(media_dir)


# --- the API ----------------------------------------------------------------------------------------

def test_the_assignment_lists_the_images_and_serves_them_to_its_link_only(cam_scene):
    scene, path = cam_scene
    mine = make_assignment(scene, start=0, end=0, worker="alice", gold=())
    theirs = make_assignment(scene, start=1, end=1, worker="bob", gold=())
    alice = worker_client(mine)
    (frame,) = alice.get(api(mine)).json()["frames"]
    url = reverse("tasks:api-frame-image", args=[mine.pk, 0, "CAM_FRONT"])
    assert frame["images"] == [{"camera": "CAM_FRONT", "width": WIDTH, "height": HEIGHT, "projection": PROJECTION,
                                "cam_from_lidar": CAM_FROM_LIDAR, "url": url}]
    res = alice.get(url)
    assert res.status_code == 200 and res["Content-Type"] == "image/png"
    assert res.getvalue() == (path.parent / "images" / "000000.png").read_bytes()  # streamed
    assert res["Cache-Control"].startswith("private, max-age=")
    assert alice.get(url, HTTP_IF_NONE_MATCH=res["ETag"]).status_code == 304
    # another assignment's link, no link, a frame outside the range, an unknown camera
    assert worker_client(theirs).get(url).status_code == 403
    assert APIClient().get(url).status_code in (401, 403)
    assert alice.get(api(mine, "frames/1/images/CAM_FRONT/")).status_code == 404
    unknown = alice.get(api(mine, "frames/0/images/CAM_BACK/"))
    assert unknown.status_code == 404 and "CAM_FRONT" in unknown.json()["detail"]


def test_width_gives_a_cached_jpeg_no_wider(cam_scene, monkeypatch):
    scene, _ = cam_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    c = worker_client(a)
    url = api(a, "frames/0/images/CAM_FRONT/")
    cache.clear()
    made = []
    real = images._resized
    monkeypatch.setattr(images, "_resized", lambda data, width: made.append(width) or real(data, width))
    res = c.get(url + "?width=100")
    assert res.status_code == 200 and res["Content-Type"] == "image/jpeg"
    im = Image.open(io.BytesIO(res.content))
    assert im.format == "JPEG" and im.width == 100 and im.height == round(HEIGHT * 100 / WIDTH)
    assert c.get(url + "?width=100").content == res.content and made == [100]  # the second one from the cache
    full = Image.open(io.BytesIO(c.get(url + "?width=4096").content))  # never enlarged
    assert full.format == "JPEG" and full.size == (WIDTH, HEIGHT)
    for bad in ("63", "4097", "abc", "-100", "1e3", "100.5", "²", "1" * 400):
        res = c.get(url + f"?width={bad}")
        assert res.status_code == 400 and "width" in res.json()["detail"], bad


def test_a_frame_without_images(tmp_path, media_dir):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2", verbosity=0)
    scene = Scene.objects.get()
    a = make_assignment(scene, start=0, end=1, gold=())
    c = worker_client(a)
    assert all(f["images"] == [] for f in c.get(api(a)).json()["frames"])
    assert c.get(api(a, "frames/0/images/image_2/")).status_code == 404
    res = c.post(api(a, "frames/0/image-click/"), {"camera": "image_2", "pixel": [10, 10]}, format="json")
    assert res.status_code == 404 and "no camera images" in res.json()["detail"]


# --- review and admin ---------------------------------------------------------------------------------

def test_review_frame_data_lists_staff_only_images(cam_scene, admin_client, client, django_user_model):
    scene, path = cam_scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    frame = scene.frames.get(index=1)
    data = admin_client.get(reverse("review:frame_data", args=[task.pk, 1])).json()
    url = reverse("review:frame_image", args=[frame.pk, "CAM_FRONT"])
    assert [i["url"] for i in data["images"]] == [url] and data["images"][0]["projection"] == PROJECTION
    res = admin_client.get(url)
    assert res.status_code == 200 and res.getvalue() == (path.parent / "images" / "000001.png").read_bytes()
    assert Image.open(io.BytesIO(admin_client.get(url + "?width=64").content)).width == 64
    assert admin_client.get(url + "?width=5").status_code == 400
    assert admin_client.get(reverse("review:frame_image", args=[frame.pk, "CAM_BACK"])).status_code == 404
    worker = django_user_model.objects.create_user("someone", password="x")
    client.force_login(worker)
    assert client.get(url).status_code == 302  # not staff: to the login page, no image
    # the admin shows the frame's images read-only
    page = admin_client.get(reverse("admin:tasks_frame_change", args=[frame.pk])).content.decode()
    assert "CAM_FRONT" in page and url in page and f"{WIDTH} x {HEIGHT}" in page


# --- export -------------------------------------------------------------------------------------------

def _reviewed(scene, box):
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1,
                                         status=AnnotationTask.Status.REVIEWED)
    report = QAReport.objects.create(task=task, key="test")
    ConsensusBox.objects.create(report=report, frame=scene.frames.get(index=0), cluster=0, class_name="Car",
                                track_id=1, accepted=True, **ConsensusBox.geometry_kwargs(box))


def test_kitti_export_writes_the_camera_calib_of_frames_with_images(cam_scene, tmp_path):
    scene, _ = cam_scene
    box = [10.0, 1.0, -0.9, 4.0, 1.7, 1.5, 0.2]
    _reviewed(scene, box)
    out = tmp_path / "out"
    summary = export_project(scene.project, "kitti-object", out)
    assert summary["frames"] == 2 and not summary["skipped"]
    text = (out / "calib" / "000000.txt").read_text()
    p2 = next(line for line in text.splitlines() if line.startswith("P2:"))
    np.testing.assert_allclose([float(v) for v in p2.split()[1:]], PROJECTION)
    tr = next(line for line in text.splitlines() if line.startswith("Tr_velo_to_cam:"))
    np.testing.assert_allclose([float(v) for v in tr.split()[1:]], CAM_FROM_LIDAR[:12])
    calib = read_kitti_calib(out / "calib" / "000000.txt")
    np.testing.assert_allclose(calib.P2.reshape(-1), PROJECTION)
    labels = read_kitti_object_labels(out / "label_2" / "000000.txt", calib)
    np.testing.assert_allclose(labels.boxes[0], box, atol=1e-6)


def test_json_export_carries_the_images(cam_scene, tmp_path):
    scene, path = cam_scene
    _reviewed(scene, [10.0, 1.0, -0.9, 4.0, 1.7, 1.5, 0.2])
    out = tmp_path / "out"
    summary = export_project(scene.project, "json", out)
    written = out / summary["scenes"][0]["file"]
    doc = json.loads(written.read_text())
    assert doc["frames"][0]["images"][0]["camera"] == "CAM_FRONT"
    back = read_json_scene(written)
    image = back.frames[1].images[0]
    assert image.camera.name == "CAM_FRONT" and (image.camera.width, image.camera.height) == (WIDTH, HEIGHT)
    np.testing.assert_allclose(image.camera.projection.reshape(-1), PROJECTION)
    assert open(image.path, "rb").read() == (path.parent / "images" / "000001.png").read_bytes()
