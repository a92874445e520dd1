"""Image click: a camera pixel becomes a one-click box (ray-cast synthetic frames, real KITTI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sane.camera import kitti_camera
from sane.errors import InputError
from sane.iou import bev_iou
from sane.metrics import class_group, scored_objects
from sane.oneclick import NO_POINTS_ON_RAY, OneClickParams, build_context, image_click, seed_from_ray
from sane.oneclick.image_click import aim_pixel
from sane.synthetic import scene_with_objects


def _scene(objects):
    frame = scene_with_objects(objects).frames[0]
    return frame, kitti_camera(frame.calib), build_context(frame.points)


def _centre_pixel(camera, box):
    (uv,), _ = camera.project_points(np.asarray(box, dtype=np.float64)[None, :3])
    return uv


@pytest.fixture(scope="module")
def two_cars():
    """A car 15 m ahead hiding most of another 30 m ahead, and a pedestrian aside."""
    return _scene([{"cls": "Car", "box": [15, 1, 0, 4.2, 1.8, 1.5, 0.3]},
                   {"cls": "Car", "box": [30, 2.5, 0, 4.2, 1.8, 1.5, -0.3]},
                   {"cls": "Pedestrian", "box": [8, -3, 0, 0.8, 0.6, 1.7, 0.0]}])


@pytest.mark.parametrize("box", [[12, 0, 0, 4.2, 1.8, 1.5, 0.3], [20, -4, 0, 4.0, 1.7, 1.5, 1.2],
                                 [30, 5, 0, 4.4, 1.8, 1.5, -0.4]])
def test_the_projected_centre_boxes_the_car(box):
    frame, camera, ctx = _scene([{"cls": "Car", "box": box}])
    ref = frame.labels.boxes[0]
    res = image_click(ctx, camera, *_centre_pixel(camera, ref))
    assert res.ok and res.reason == ""
    assert bev_iou(res.box, ref) > 0.7
    assert res.class_name == "Car"
    click = np.array(res.diagnostics["click"])
    assert click.shape == (3,) and bev_iou(np.r_[click, 0.1, 0.1, 0.1, 0.0], ref) > 0  # on the car
    assert res.diagnostics["camera"] == "image_2"


def test_the_sky_gives_no_box(two_cars):
    _, camera, ctx = two_cars
    res = image_click(ctx, camera, 600.0, 5.0)
    assert not res.ok and res.box is None and res.reason == NO_POINTS_ON_RAY
    assert "no object-like points" in res.diagnostics["detail"]
    assert res.diagnostics["click"] is None and res.indices.size == 0


def test_the_road_gives_no_box(two_cars):
    _, camera, ctx = two_cars
    assert image_click(ctx, camera, 300.0, 360.0).reason == NO_POINTS_ON_RAY  # road just ahead


def test_a_pixel_outside_the_image_is_refused(two_cars):
    _, camera, ctx = two_cars
    for u, v in [(-1, 100), (camera.width, 100), (100, camera.height + 5), (float("nan"), 3)]:
        res = image_click(ctx, camera, u, v)
        assert not res.ok and "outside" in res.reason


def test_the_nearer_object_on_the_ray_wins(two_cars):
    frame, camera, ctx = two_cars
    near, far = frame.labels.boxes[0], frame.labels.boxes[1]
    res = image_click(ctx, camera, *_centre_pixel(camera, far))  # the far car's centre is hidden
    assert res.ok
    assert bev_iou(res.box, near) > 0.7 and bev_iou(res.box, far) == 0.0


def test_aiming_at_a_partly_hidden_car_finds_its_visible_part(two_cars):
    frame, camera, ctx = two_cars
    far = frame.labels.boxes[1]
    pixel = aim_pixel(ctx, camera, far)
    assert pixel is not None
    assert np.linalg.norm(pixel - _centre_pixel(camera, far)) > 1.0  # not the hidden centre
    res = image_click(ctx, camera, *pixel)
    assert res.ok and bev_iou(res.box, far) > 0.5
    near = frame.labels.boxes[0]  # a visible centre is aimed at as it is
    assert np.allclose(aim_pixel(ctx, camera, near), _centre_pixel(camera, near))


def test_seed_from_ray_without_a_focal_length_and_bad_rays(two_cars):
    frame, camera, ctx = two_cars
    ped = frame.labels.boxes[2]
    origin, direction = camera.pixel_ray(*_centre_pixel(camera, ped))
    seed = seed_from_ray(ctx, origin, direction * 3.0)  # the fixed half-angle; any length
    assert seed is not None and np.hypot(*(seed[:2] - ped[:2])) < 0.6
    assert seed_from_ray(ctx, origin, -direction) is None  # behind the camera
    with pytest.raises(InputError):
        seed_from_ray(ctx, origin, np.zeros(3))
    with pytest.raises(InputError):
        seed_from_ray(ctx, origin, direction, OneClickParams(ray_min_points=0))


def test_ray_parameters_are_user_settings():
    prm = OneClickParams.from_dict({"ray_pixels": 12.0, "ray_min_points": 5})
    assert prm.ray_pixels == 12.0 and prm.to_dict()["ray_widen"] == 3
    with pytest.raises(InputError):
        OneClickParams.from_dict({"ray_pixels": "wide"})


# --- real KITTI object frames -------------------------------------------------------------------

def _vehicle_recall(folders, aim: bool) -> tuple[int, float, float]:
    """(objects, recall@0.5, mean IoU over IoU > 0) of image clicks on the untruncated, at most
    partly occluded vehicles with >= 20 points whose centre projects into the image."""
    from PIL import Image

    from sane.io import load_dataset

    ious = []
    for folder in folders:
        for scene in load_dataset(folder):
            for frame in scene.frames:
                image = Path(folder) / "training" / "image_2" / f"{frame.frame_id}.png"
                if not image.exists():
                    continue
                with Image.open(image) as im:
                    width, height = im.size
                images = getattr(frame, "images", None)
                camera = images[0].camera if images else kitti_camera(frame.calib, width, height)
                ctx = build_context(frame.points)
                lab = frame.labels
                keep, _ = scored_objects(frame.points, lab.boxes, lab.classes, 20)
                for m in keep:
                    if class_group(lab.classes[m]) != "vehicle" or lab.attrs["truncated"][m] >= 0.1 \
                            or lab.attrs["occluded"][m] > 1:
                        continue
                    ref = lab.boxes[m]
                    (uv,), (depth,) = camera.project_points(ref[None, :3])
                    if not (depth > 0.1 and 0 <= uv[0] < width and 0 <= uv[1] < height):
                        continue
                    pixel = aim_pixel(ctx, camera, ref) if aim else uv
                    res = image_click(ctx, camera, *pixel) if pixel is not None else None
                    ious.append(float(bev_iou(res.box, ref)) if res is not None and res.ok else 0.0)
                frame.drop_points()
    a = np.array(ious)
    return a.size, float(np.mean(a >= 0.5)), float(a[a > 0].mean())


def test_image_clicks_on_real_kitti_vehicles(data_dir):
    folders = [data_dir / "kitti" / "object", data_dir / "kitti" / "object_extra"]
    if not all((f / "training" / "image_2").is_dir() for f in folders):
        pytest.skip("the KITTI object folders have no image_2")
    n, recall, mean_iou = _vehicle_recall(folders, aim=False)
    # measured (issue 18): 45 vehicles, recall@0.5 0.76, mean IoU 0.69 (point-cloud clicks 0.84, 0.71)
    assert n >= 30
    assert recall >= 0.55 and mean_iou >= 0.6
    n_aim, recall_aim, _ = _vehicle_recall(folders, aim=True)
    assert n_aim == n and recall_aim >= recall - 0.03  # measured: 0.78, aiming at what shows
