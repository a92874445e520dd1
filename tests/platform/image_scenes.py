"""Small scenes with camera images for the platform tests, made under a test's tmp_path (never in the repo):
a two-frame ``sane-scene`` JSON folder with Pillow-made images, and one real KITTI object frame copied
from the shared data."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

# a KITTI-like camera 2 (P2 of KITTI's 2011_09_26 drive) and its rectified LiDAR -> camera transform
PROJECTION = [721.5377, 0.0, 609.5593, 44.85728, 0.0, 721.5377, 172.854, 0.2163791, 0.0, 0.0, 1.0, 0.002745884]
CAM_FROM_LIDAR = [0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, -0.08, 1.0, 0.0, 0.0, -0.27, 0.0, 0.0, 0.0, 1.0]
WIDTH, HEIGHT = 320, 96


def image_bytes(fmt: str = "PNG", width: int = WIDTH, height: int = HEIGHT, seed: int = 0) -> bytes:
    """A noisy image (so PNG and JPEG sizes are realistic) in ``fmt``."""
    import io

    from PIL import Image

    rng = np.random.default_rng(seed)
    pixels = rng.integers(0, 255, size=(height, width, 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, fmt)
    return buf.getvalue()


def json_scene(root: Path, frames: int = 2, fmt: str = "PNG", scene_id: str = "cam-scene") -> Path:
    """``root/scene.json``: ``frames`` frames of a few hundred points, each with one camera image."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "points").mkdir(exist_ok=True)
    (root / "images").mkdir(exist_ok=True)
    rng = np.random.default_rng(7)
    entries = []
    ext = ".png" if fmt == "PNG" else ".jpg"
    for k in range(frames):
        pts = np.column_stack([rng.uniform(2, 30, 400), rng.uniform(-8, 8, 400), rng.uniform(-1.7, 1.0, 400),
                               rng.uniform(0, 1, 400)]).astype("<f4")
        (root / "points" / f"{k:06d}.bin").write_bytes(pts.tobytes())
        (root / "images" / f"{k:06d}{ext}").write_bytes(image_bytes(fmt, seed=k))
        entries.append({"frame_id": f"{k:06d}", "points": f"points/{k:06d}.bin",
                        "boxes": [{"box": [10.0, 1.0, -0.9, 4.0, 1.7, 1.5, 0.2], "class": "Car", "track_id": 1}],
                        "images": [{"camera": "CAM_FRONT", "file": f"images/{k:06d}{ext}", "width": WIDTH,
                                    "height": HEIGHT, "projection": PROJECTION, "cam_from_lidar": CAM_FROM_LIDAR}]})
    path = root / "scene.json"
    path.write_text(json.dumps({"format": "sane-scene", "version": 1, "scene_id": scene_id, "frames": entries}))
    return path


def edit_image_entry(path: Path, frame: int = 1, **changes) -> None:
    """Change the image entry of ``frame`` in the scene file (``file``, ``width``, ...)."""
    doc = json.loads(path.read_text())
    doc["frames"][frame]["images"][0].update(changes)
    path.write_text(json.dumps(doc))


def copy_kitti_object_frame(kitti_object_dir: Path, stem: str, dest: Path) -> Path:
    """A KITTI object folder ``dest/training`` holding frame ``stem`` only (velodyne, calib, label_2,
    image_2), copied from the shared data."""
    src = kitti_object_dir / "training"
    out = dest / "training"
    for sub, ext in (("velodyne", ".bin"), ("calib", ".txt"), ("label_2", ".txt"), ("image_2", ".png")):
        (out / sub).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / sub / f"{stem}{ext}", out / sub / f"{stem}{ext}")
    return out
