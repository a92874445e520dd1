"""JSON scenes (``sane-scene``) for the browser tests of the camera panel, made under a test's tmp_path,
never in the repository:

- ``two_camera_scene``: a car ahead of the sensor (+x) and one behind it (-x), "front" looking along +x
  and "back" along -x, each with a Pillow-made image of one colour (so a test can tell on the canvas
  which image is shown);
- ``one_camera_scene``: the "front" camera alone (a sky-and-road image), two cars ahead and one behind,
  with or without the image: the panel's tests when the real KITTI frame is absent."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 640, 360
# KITTI-like intrinsics for a 640 x 360 image (K, row-major)
INTRINSICS = [500.0, 0.0, 320.0, 0.0, 500.0, 180.0, 0.0, 0.0, 1.0]
# camera (x right, y down, z forward) from LiDAR (x forward, y left, z up), camera 0.1 m above the LiDAR
FRONT_FROM_LIDAR = [0.0, -1.0, 0.0, 0.0,
                    0.0, 0.0, -1.0, 0.1,
                    1.0, 0.0, 0.0, 0.0,
                    0.0, 0.0, 0.0, 1.0]
BACK_FROM_LIDAR = [0.0, 1.0, 0.0, 0.0,
                   0.0, 0.0, -1.0, 0.1,
                   -1.0, 0.0, 0.0, 0.0,
                   0.0, 0.0, 0.0, 1.0]
FILLS = {"front": (200, 40, 40), "back": (40, 60, 200)}  # the images' colours
# the two cars [x, y, z, l, w, h, yaw] (z: the box centre, the ground at z = -1.7)
FRONT_CAR = [10.0, 0.6, -0.95, 4.0, 1.7, 1.5, 0.15]
BACK_CAR = [-9.0, -0.8, -0.95, 4.2, 1.8, 1.5, -0.1]
CARS = {"front": FRONT_CAR, "back": BACK_CAR}


def side_of(box) -> str:
    """The camera that sees a box of this scene: "front" ahead of the sensor, "back" behind it."""
    return "front" if box[0] > 0 else "back"


def _png(colour, width=WIDTH, height=HEIGHT) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (width, height), colour).save(buf, "PNG")
    return buf.getvalue()


def _box_surface(box, n, rng) -> np.ndarray:
    """n points on the sides and the top of a box (what a LiDAR sees of a car), (n, 3)."""
    x, y, z, length, width, height, yaw = box
    face = rng.integers(0, 5, n)  # 0..3: the sides, 4: the top
    u, v = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    lx = np.select([face == 0, face == 1], [np.full(n, 0.5), np.full(n, -0.5)], u) * length
    ly = np.select([face == 2, face == 3], [np.full(n, 0.5), np.full(n, -0.5)], np.where(face < 2, u, v)) * width
    lz = np.where(face == 4, 0.5, v) * height
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly, z + lz])


def _ground(rng, n=3000, near=2.0, far=30.0) -> np.ndarray:
    """n points of a flat ground (z = -1.7) in a ring around the sensor, (n, 3)."""
    r, a = np.sqrt(rng.uniform(near ** 2, far ** 2, n)), rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a), rng.normal(-1.7, 0.02, n)])


def _write_scene(root: Path, scene_id: str, cars: list, images: list, frames: int, seed: int) -> Path:
    """``root/scene.json``: ``frames`` frames, each with the cars (labels, track k + 1 for car k, all of them
    driving on 0.5 m along x a frame) on a ground of points, and the image entries given (the same on
    every frame)."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "points").mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    entries = []
    for k in range(frames):
        shift = 0.5 * k
        boxes = [[car[0] + shift, *car[1:]] for car in cars]
        xyz = np.vstack([_ground(rng), *(_box_surface(b, 700, rng) for b in boxes)])
        pts = np.column_stack([xyz, rng.uniform(0, 1, len(xyz))]).astype("<f4")
        (root / "points" / f"{k:06d}.bin").write_bytes(pts.tobytes())
        entry = {"frame_id": f"{k:06d}", "points": f"points/{k:06d}.bin",
                 "boxes": [{"box": b, "class": "Car", "track_id": i + 1} for i, b in enumerate(boxes)]}
        if images:
            entry["images"] = images
        entries.append(entry)
    path = root / "scene.json"
    path.write_text(json.dumps({"format": "sane-scene", "version": 1, "scene_id": scene_id, "frames": entries}))
    return path


def two_camera_scene(root: Path, frames: int = 2, scene_id: str = "two-cameras") -> Path:
    """``root/scene.json``: ``frames`` frames, each with the two cars (labels, track 1 ahead, 2 behind), a
    ground of points around the sensor and the "front" and "back" images (front by its intrinsics, back
    by its projection [K | 0])."""
    (root / "images").mkdir(parents=True, exist_ok=True)
    K = np.array(INTRINSICS).reshape(3, 3)
    projection = np.hstack([K, np.zeros((3, 1))]).reshape(-1).tolist()
    for name, colour in FILLS.items():
        (root / "images" / f"{name}.png").write_bytes(_png(colour))
    common = {"width": WIDTH, "height": HEIGHT}
    images = [{"camera": "front", "file": "images/front.png", "intrinsics": INTRINSICS,
               "cam_from_lidar": FRONT_FROM_LIDAR, **common},
              {"camera": "back", "file": "images/back.png", "projection": projection,
               "cam_from_lidar": BACK_FROM_LIDAR, **common}]
    return _write_scene(root, scene_id, [FRONT_CAR, BACK_CAR], images, frames, seed=18)


# --- one camera: the panel's tests on a bare checkout (tests/browser/test_camera_panel.py) -------------

ONE_CAMERA = "front"
# the cars of the one-camera scene: two ahead (the camera sees both, wholly), one behind (it sees none of it)
SIDE_CAR = [17.0, -4.0, -0.9, 4.4, 1.8, 1.6, 0.05]
ONE_CAMERA_CARS = [FRONT_CAR, SIDE_CAR, BACK_CAR]
SKY, ROAD = (150, 190, 230), (90, 90, 95)  # the one-camera image: sky above the horizon (v < cy), road below


def _street_png() -> bytes:
    """A 640 x 360 street-like image: the sky above the horizon row (the camera's cy), the road below."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (WIDTH, HEIGHT), ROAD)
    ImageDraw.Draw(img).rectangle([0, 0, WIDTH - 1, int(INTRINSICS[5]) - 1], fill=SKY)
    buf = io.BytesIO()
    img.save(buf, "PNG")
    return buf.getvalue()


def one_camera_scene(root: Path, frames: int = 1, scene_id: str = "one-camera", image: bool = True) -> Path:
    """``root/scene.json``: ``frames`` frames of ``ONE_CAMERA_CARS`` (labels, tracks 1-3) on a ground of
    points, with one camera, ``ONE_CAMERA`` ("front", along +x, the pose and intrinsics of
    ``engine_cameras()["front"]``), when ``image``; without it the same points and labels, no image.

    Every point lies below the camera (the car tops at z <= -0.1, the camera at +0.1), so the rows above
    the horizon (v < 180, the top half of the image) see no point: a click there finds nothing."""
    images = []
    if image:
        (root / "images").mkdir(parents=True, exist_ok=True)
        (root / "images" / "front.png").write_bytes(_street_png())
        images = [{"camera": ONE_CAMERA, "file": "images/front.png", "intrinsics": INTRINSICS,
                   "cam_from_lidar": FRONT_FROM_LIDAR, "width": WIDTH, "height": HEIGHT}]
    return _write_scene(root, scene_id, ONE_CAMERA_CARS, images, frames, seed=32)


def engine_cameras() -> dict:
    """The two cameras as ``sane.camera.Camera`` (what the page's projection must agree with)."""
    from sane.camera import Camera

    K = np.array(INTRINSICS).reshape(3, 3)
    projection = np.hstack([K, np.zeros((3, 1))])
    return {name: Camera(name=name, projection=projection, cam_from_lidar=np.array(m, dtype=np.float64).reshape(4, 4),
                         width=WIDTH, height=HEIGHT)
            for name, m in (("front", FRONT_FROM_LIDAR), ("back", BACK_FROM_LIDAR))}


def open_review_with_image(chromium, live_server, client, admin_user, task):
    """The review page of ``task`` on frame 0, signed in as staff, once its camera image is drawn:
    (context, page, errors), errors collecting page errors and console errors."""
    from django.urls import reverse

    client.force_login(admin_user)
    context = chromium.new_context(viewport={"width": 1440, "height": 900})
    context.add_cookies([{"name": "sessionid", "value": client.cookies["sessionid"].value, "url": live_server.url}])
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    page.goto(f"{live_server.url}{reverse('review:task', args=[task.pk])}?frame=0")
    page.wait_for_function("document.body.dataset.reviewReady !== undefined", timeout=60_000)
    assert page.evaluate("document.body.dataset.reviewReady") == "1"
    page.wait_for_function("document.getElementById('review-camera').dataset.imageWidth > 0", timeout=30_000)
    return context, page, errors
