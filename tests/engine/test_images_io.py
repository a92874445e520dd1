"""Camera images at import: Pillow-made files in tmp_path, the KITTI and JSON readers, real data."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PIL import Image

from sane.camera import kitti_camera
from sane.errors import InputError
from sane.io.images import check_image
from sane.io.json_scene import read_json_scene, write_json_scene
from sane.io.layouts import load_dataset

P2 = "7.07e+02 0 6.04e+02 4.5e+01 0 7.07e+02 1.8e+02 -3.4e-01 0 0 1 5e-03"
R0 = "1 0 0 0 1 0 0 0 1"
TR = "0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27"


def _image(path, size=(64, 48), fmt="PNG"):
    rgb = np.random.default_rng(0).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    Image.fromarray(rgb).save(path, format=fmt)
    return path


def _cut(path, keep=0.6):
    data = open(path, "rb").read()
    with open(path, "wb") as fh:
        fh.write(data[: int(len(data) * keep)])
    return path


# --- check_image ------------------------------------------------------------------------------


def test_check_png_and_jpeg(tmp_path):
    assert check_image(_image(tmp_path / "a.png")) == (64, 48, "PNG")
    assert check_image(_image(tmp_path / "b.jpg", fmt="JPEG"), 64, 48) == (64, 48, "JPEG")


@pytest.mark.parametrize("name, fmt", [("t.png", "PNG"), ("t.jpg", "JPEG")])
def test_truncated_image_refused(tmp_path, name, fmt):
    path = _cut(_image(tmp_path / name, size=(200, 150), fmt=fmt))
    with pytest.raises(InputError, match="not a readable") as exc:
        check_image(path)
    assert exc.value.path == str(path)


def test_png_missing_only_its_end_refused(tmp_path):
    path = _cut(_image(tmp_path / "e.png", size=(200, 150)), keep=0.98)
    with pytest.raises(InputError, match="not a readable"):
        check_image(path)


def test_wrong_size_refused(tmp_path):
    path = _image(tmp_path / "a.png")
    with pytest.raises(InputError, match="64x48 pixels, its camera expects 64x50"):
        check_image(path, 64, 50)


def test_other_files_refused(tmp_path):
    with pytest.raises(InputError, match="missing image file"):
        check_image(tmp_path / "nope.png")
    with pytest.raises(InputError, match="missing image file"):
        check_image(tmp_path)
    gif = tmp_path / "a.gif"
    Image.new("P", (8, 8)).save(gif)
    with pytest.raises(InputError, match="GIF is not PNG or JPEG"):
        check_image(gif)
    txt = tmp_path / "a.png.txt"
    txt.write_text("not an image")
    with pytest.raises(InputError, match="not a readable"):
        check_image(txt)


# --- KITTI layouts ------------------------------------------------------------------------------


def _object_folder(root, frames=("000000", "000001")):
    for stem in frames:
        (root / "velodyne").mkdir(parents=True, exist_ok=True)
        (root / "calib").mkdir(exist_ok=True)
        np.zeros((5, 4), np.float32).tofile(root / "velodyne" / f"{stem}.bin")
        (root / "calib" / f"{stem}.txt").write_text(
            f"P2: {P2}\nR0_rect: {R0}\nTr_velo_to_cam: {TR}\n")
    return root


def test_kitti_object_attaches_images(tmp_path):
    root = _object_folder(tmp_path / "training")
    _image(root / "image_2" / "000000.png", size=(120, 40))
    frames = load_dataset(tmp_path)[0].frames
    assert len(frames[0].images) == 1 and frames[1].images == []  # 000001 has no image
    image = frames[0].images[0]
    assert image.path == str(root / "image_2" / "000000.png")
    cam = image.camera
    expected = kitti_camera(frames[0].calib, 120, 40)
    assert (cam.name, cam.width, cam.height) == ("image_2", 120, 40)
    np.testing.assert_array_equal(cam.projection, expected.projection)
    np.testing.assert_array_equal(cam.cam_from_lidar, expected.cam_from_lidar)


def test_kitti_object_bad_image_fails_the_import(tmp_path):
    root = _object_folder(tmp_path / "training")
    bad = _cut(_image(root / "image_2" / "000001.png", size=(200, 100)))
    with pytest.raises(InputError) as exc:
        load_dataset(tmp_path)
    assert exc.value.path == str(bad)


def test_kitti_tracking_attaches_images(tmp_path):
    root = tmp_path / "training"
    (root / "velodyne" / "0003").mkdir(parents=True)
    (root / "calib").mkdir()
    for n in (0, 1):
        np.zeros((5, 4), np.float32).tofile(root / "velodyne" / "0003" / f"{n:06d}.bin")
    (root / "calib" / "0003.txt").write_text(f"P2 {P2}\nR_rect {R0}\nTr_velo_cam {TR}\n")
    _image(root / "image_02" / "0003" / "000001.png", size=(90, 30))
    (scene,) = load_dataset(tmp_path)
    assert scene.frames[0].images == []
    (image,) = scene.frames[1].images
    assert (image.camera.width, image.camera.height) == (90, 30)
    assert image.path.endswith(os.path.join("image_02", "0003", "000001.png"))


# --- JSON scenes ------------------------------------------------------------------------------

K = [500.0, 0.0, 32.0, 0.0, 500.0, 24.0, 0.0, 0.0, 1.0]
CAM_FROM_LIDAR = [0, -1, 0, 0, 0, 0, -1, 0, 1, 0, 0, 0, 0, 0, 0, 1]


def _json_scene(tmp_path, **image):
    np.zeros((5, 4), np.float32).tofile(tmp_path / "p.bin")
    entry = {"camera": "CAM_FRONT", "file": "img/front.jpg", "width": 64, "height": 48,
             "intrinsics": K, "cam_from_lidar": CAM_FROM_LIDAR, **image}
    entry = {k: v for k, v in entry.items() if v is not None}
    doc = {"format": "sane-scene", "version": 1, "scene_id": "s",
           "frames": [{"frame_id": "0", "points": "p.bin", "images": [entry]}]}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(doc))
    return path


def test_json_scene_images(tmp_path):
    _image(tmp_path / "img" / "front.jpg", fmt="JPEG")
    scene = read_json_scene(_json_scene(tmp_path))
    (image,) = scene.frames[0].images
    assert image.path == str(tmp_path / "img" / "front.jpg")
    cam = image.camera
    assert (cam.name, cam.width, cam.height) == ("CAM_FRONT", 64, 48)
    np.testing.assert_array_equal(cam.projection[:, :3], np.reshape(K, (3, 3)))
    np.testing.assert_array_equal(cam.projection[:, 3], 0.0)
    uv, depth = cam.project_points([[10.0, 0.0, 0.0]])  # straight ahead: the principal point
    np.testing.assert_allclose(uv[0], [32.0, 24.0])
    np.testing.assert_allclose(depth, [10.0])


def test_json_scene_projection_and_several_cameras(tmp_path):
    _image(tmp_path / "img" / "front.jpg", fmt="JPEG")
    _image(tmp_path / "img" / "left.png", size=(32, 32))
    path = _json_scene(tmp_path)
    doc = json.loads(path.read_text())
    proj = [500.0, 0, 32, 0, 0, 500, 24, 0, 0, 0, 1, 0]
    doc["frames"][0]["images"].append({"camera": "CAM_LEFT", "file": "img/left.png",
                                       "width": 32, "height": 32, "projection": proj,
                                       "cam_from_lidar": CAM_FROM_LIDAR})
    path.write_text(json.dumps(doc))
    images = read_json_scene(path).frames[0].images
    assert [i.camera.name for i in images] == ["CAM_FRONT", "CAM_LEFT"]


@pytest.mark.parametrize("change, match", [
    ({"file": "../front.jpg"}, "leaves the scene's folder"),
    ({"file": "/etc/passwd"}, "leaves the scene's folder"),
    ({"file": "img/none.jpg"}, "missing image file"),
    ({"width": 65}, "64x48 pixels, its camera expects 65x48"),
    ({"intrinsics": [1, 2, 3]}, "9 numbers"),
    ({"intrinsics": None}, "lacks 'projection' or 'intrinsics'"),
    ({"projection": [0.0] * 12}, "not both"),
    ({"cam_from_lidar": [1] * 12}, "16 numbers"),
    ({"camera": ""}, "camera name"),
    ({"height": 0}, "height"),
])
def test_json_scene_bad_images_refused(tmp_path, change, match):
    _image(tmp_path / "img" / "front.jpg", fmt="JPEG")
    with pytest.raises(InputError, match=match):
        read_json_scene(_json_scene(tmp_path, **change))


def test_json_scene_symlink_out_refused(tmp_path):
    outside = _image(tmp_path / "outside" / "x.jpg", fmt="JPEG")
    scene_dir = tmp_path / "scene"
    (scene_dir / "img").mkdir(parents=True)
    os.symlink(outside, scene_dir / "img" / "front.jpg")
    with pytest.raises(InputError, match="resolves outside"):
        read_json_scene(_json_scene(scene_dir))


def test_json_scene_truncated_image_fails_the_import(tmp_path):
    _cut(_image(tmp_path / "img" / "front.jpg", size=(64, 48), fmt="JPEG"))
    with pytest.raises(InputError, match="not a readable"):
        read_json_scene(_json_scene(tmp_path))


def test_json_scene_duplicate_camera_refused(tmp_path):
    _image(tmp_path / "img" / "front.jpg", fmt="JPEG")
    path = _json_scene(tmp_path)
    doc = json.loads(path.read_text())
    doc["frames"][0]["images"].append(doc["frames"][0]["images"][0])
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="appears twice"):
        read_json_scene(path)


def test_json_scene_write_round_trip(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    _image(src / "img" / "front.jpg", fmt="JPEG")
    scene = read_json_scene(_json_scene(src))
    out = tmp_path / "out" / "scene.json"  # the image lies outside: it is copied next to it
    write_json_scene(out, scene, points_dir=tmp_path / "out" / "points")
    back = read_json_scene(out).frames[0].images[0]
    assert back.path == str(tmp_path / "out" / "images" / "0_CAM_FRONT.jpg")
    orig = scene.frames[0].images[0].camera
    np.testing.assert_array_equal(back.camera.projection, orig.projection)
    np.testing.assert_array_equal(back.camera.cam_from_lidar, orig.cam_from_lidar)
    inside = src / "again.json"  # the image lies inside: referenced in place
    write_json_scene(inside, scene)
    assert read_json_scene(inside).frames[0].images[0].path == str(src / "img" / "front.jpg")


def test_frames_without_images_are_unchanged(tmp_path):
    np.zeros((5, 4), np.float32).tofile(tmp_path / "p.bin")
    doc = {"format": "sane-scene", "version": 1, "scene_id": "s",
           "frames": [{"frame_id": "0", "points": "p.bin"}]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    scene = read_json_scene(tmp_path / "s.json")
    assert scene.frames[0].images == []
    write_json_scene(tmp_path / "t.json", scene)
    assert "images" not in json.loads((tmp_path / "t.json").read_text())["frames"][0]


# --- real data ----------------------------------------------------------------------------------


def test_real_kitti_object_images(kitti_object_dir):
    (scene,) = load_dataset(kitti_object_dir)
    for frame in scene.frames:
        (image,) = frame.images
        cam = image.camera
        assert image.path == str(kitti_object_dir / "training" / "image_2" / f"{frame.frame_id}.png")
        assert 1200 <= cam.width <= 1250 and 360 <= cam.height <= 380
        expected = kitti_camera(frame.calib, cam.width, cam.height)
        np.testing.assert_array_equal(cam.projection, expected.projection)
        np.testing.assert_array_equal(cam.cam_from_lidar, expected.cam_from_lidar)
        assert check_image(image.path, cam.width, cam.height)[2] == "PNG"
