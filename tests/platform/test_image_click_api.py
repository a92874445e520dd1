"""The image click over the API on a real KITTI object frame (copied to tmp_path at test time): the pixel
at a near car's projected centre gives one-click's box of that car; the ``oneclick`` feature, the camera
and the pixel are checked like the other assists (on the real frame where the data is, required under
CI=true, else on a synthetic one-camera JSON scene: those checks are not about the data)."""

from __future__ import annotations

import numpy as np
import pytest
from django.core.management import call_command

from sane.boxes import points_in_box
from sane.io import load_dataset
from sane.iou import bev_iou
from tasks.models import AnnotationEvent, FrameImage, ReferenceBox, Scene
from tests.conftest import IN_CI, shared_data_dir
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.image_scenes import HEIGHT, WIDTH, copy_kitti_object_frame, json_scene
from tests.platform.test_api import api, make_assignment, worker_client

pytestmark = pytest.mark.django_db


def _near_car_frame(kitti_object_dir) -> str:
    """The first KITTI object frame with a camera image and a Car within 20 m holding 200+ points whose
    centre projects inside the image."""
    (scene,) = load_dataset(kitti_object_dir)
    for frame in scene.frames[:30]:
        if not frame.images:
            continue
        camera = frame.images[0].camera
        for box, cls in zip(frame.labels.boxes, frame.labels.classes):
            uv, depth = camera.project_points(box[None, :3])
            if (cls == "Car" and np.hypot(*box[:2]) < 20 and points_in_box(frame.points[:, :3], box).sum() >= 200
                    and depth[0] > 0 and 0 <= uv[0, 0] < camera.width and 0 <= uv[0, 1] < camera.height):
                return frame.frame_id
    pytest.skip("no KITTI object frame with a near car in the shared data")


@pytest.fixture
def kitti_frame(kitti_object_dir, tmp_path, media_dir):
    stem = _near_car_frame(kitti_object_dir)
    root = copy_kitti_object_frame(kitti_object_dir, stem, tmp_path / "kitti")
    call_command("import_scenes", "--project", "p", str(root), verbosity=0)
    scene = Scene.objects.get()
    frame = scene.frames.get()
    image = FrameImage.objects.get(frame=frame)
    camera = image.camera_model()
    cars = [r for r in ReferenceBox.objects.filter(frame=frame, class_name="Car")
            if np.hypot(r.x, r.y) < 20 and camera.project_points(r.as_array()[None, :3])[1][0] > 0]
    ref = min(cars, key=lambda r: np.hypot(r.x, r.y))
    (centre,), _ = camera.project_points(ref.as_array()[None, :3])
    return scene, image, ref, [float(centre[0]), float(centre[1])]


@pytest.fixture
def camera_frame(request, tmp_path, media_dir):
    """(scene, image row, pixel, camera name): the real KITTI frame when the data is there (or CI), else a
    synthetic JSON scene of one frame and one camera."""
    if (shared_data_dir() / "kitti").is_dir() or IN_CI:
        scene, image, _, pixel = request.getfixturevalue("kitti_frame")
        return scene, image, pixel, "image_2"
    call_command("import_scenes", "--project", "p", str(json_scene(tmp_path / "scene", frames=1)), verbosity=0)
    scene = Scene.objects.get()
    image = FrameImage.objects.get(frame__scene=scene)
    return scene, image, [WIDTH / 2.0, HEIGHT / 2.0], image.camera


def test_a_click_at_a_near_cars_centre_boxes_that_car(kitti_frame):
    scene, image, ref, pixel = kitti_frame
    a = make_assignment(scene, start=0, end=0, gold=())
    c = worker_client(a)
    (frame,) = c.get(api(a)).json()["frames"]
    assert [i["camera"] for i in frame["images"]] == ["image_2"]
    assert (frame["images"][0]["width"], frame["images"][0]["height"]) == (image.width, image.height)
    res = c.post(api(a, "frames/0/image-click/"), {"camera": "image_2", "pixel": pixel}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["ok"], body
    assert bev_iou(np.array(body["box"]), ref.as_array()) >= 0.7
    assert body["class_name"] in ("Car", "Van", None) and body["point_count"] > 20
    assert body["click"] is not None and points_in_box(np.array([body["click"]]), ref.as_array(), 0.3)[0]
    for key in ("reason", "ms", "context_cached", "track_size", "diagnostics"):
        assert key in body
    event = AnnotationEvent.objects.filter(assignment=a, kind="oneclick").get()
    assert event.data["camera"] == "image_2" and event.data["ok"]
    # the sky shows nothing: a clear "no points on the ray" answer, no box
    sky = c.post(api(a, "frames/0/image-click/"), {"camera": "image_2", "pixel": [pixel[0], 1.0]}, format="json")
    assert sky.status_code == 200 and not sky.json()["ok"] and sky.json()["box"] is None


def test_image_click_refusals(camera_frame):
    scene, image, pixel, cam = camera_frame
    a = make_assignment(scene, start=0, end=0, gold=())
    c = worker_client(a)
    url = api(a, "frames/0/image-click/")
    unknown = c.post(url, {"camera": "CAM_BACK", "pixel": pixel}, format="json")
    assert unknown.status_code == 404 and cam in unknown.json()["detail"]
    for outside in ([image.width, 10], [-0.5, 10], [10, image.height], [10, -1]):
        res = c.post(url, {"camera": cam, "pixel": outside}, format="json")
        assert res.status_code == 400 and "outside" in res.json()["detail"], outside
    for body in ({"camera": cam}, {"camera": cam, "pixel": [1, 2, 3]},
                 {"camera": cam, "pixel": ["1", 2]}, {"camera": 2, "pixel": [1, 2]},
                 {"camera": cam, "pixel": [1, 2], "params": {}}, {"camera": cam, "pixel": [1, 2],
                                                                        "track_id": "3"}):
        assert c.post(url, body, format="json").status_code == 400, body
    assert c.post(api(a, "frames/1/image-click/"), {"camera": cam, "pixel": pixel},
                  format="json").status_code == 404
    baseline = make_assignment(scene, start=0, end=0, worker="w2", tool_config="baseline", gold=())
    refused = worker_client(baseline).post(api(baseline, "frames/0/image-click/"),
                                           {"camera": cam, "pixel": pixel}, format="json")
    assert refused.status_code == 403 and refused.json()["configuration"] == "baseline"
    assert not AnnotationEvent.objects.filter(assignment=baseline, kind="oneclick").exists()


def test_image_click_is_throttled_like_oneclick(camera_frame, settings):
    scene, _, pixel, cam = camera_frame
    settings.SANE_API_RATES = {**settings.SANE_API_RATES, "oneclick": "2/min"}
    a = make_assignment(scene, start=0, end=0, gold=())
    c = worker_client(a)
    codes = [c.post(api(a, "frames/0/image-click/"), {"camera": cam, "pixel": [5.0, 5.0]},
                    format="json").status_code for _ in range(2)]
    codes.append(c.post(api(a, "frames/0/oneclick/"), {"click": [10.0, 0.0, 0.0]}, format="json").status_code)
    assert codes == [200, 200, 429]  # one budget with one-click


def test_schema_documents_the_image_endpoints(admin_client):
    schema = admin_client.get("/api/schema/").content.decode()
    assert "/api/assignments/{id}/frames/{index}/images/{camera}/" in schema
    assert "/api/assignments/{id}/frames/{index}/image-click/" in schema and "image/png" in schema
