"""Camera images of a frame: checked when a scene is read, so a bad file fails the whole import.

``check_image`` opens a file with Pillow, verifies it, then decodes it fully from a fresh open
(``verify`` alone misses a truncated PNG's missing rows), and accepts only PNG and JPEG whose size
matches the camera's. Readers: ``kitti_object_image`` (``image_2/<stem>.png``),
``kitti_tracking_image`` (``image_02/SSSS/<frame>.png``) and ``read_json_images`` /
``images_to_json`` for the ``images`` list of a ``sane-scene`` frame (see ``sane.io.json_scene``).
A file the scene names outside its own folder (absolute, ``..``, or a symlink out) is refused.
"""

from __future__ import annotations

import os
import re
import shutil
import warnings

from sane.camera import Camera, kitti_camera
from sane.errors import InputError
from sane.scene import FrameImage

FORMATS = ("PNG", "JPEG")
CONTENT_TYPES = {"PNG": "image/png", "JPEG": "image/jpeg"}
SUFFIX = {"PNG": ".png", "JPEG": ".jpg"}
MAX_IMAGE_BYTES = 64 * 1024 * 1024  # 64 MiB
MAX_IMAGE_PIXELS = 50_000_000  # far above any automotive camera; stops decompression bombs


def check_image(path, width=None, height=None) -> tuple[int, int, str]:
    """(width, height, "PNG" | "JPEG") of a fully decodable image; InputError naming the file
    when it is missing, too big, not PNG/JPEG, corrupt or truncated, or not width x height."""
    from PIL import Image  # Pillow: only readers of images pay for the import

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError("missing image file", path)
    size = os.path.getsize(path)
    if size > MAX_IMAGE_BYTES:
        raise InputError(f"image has {size:,} bytes, more than the limit of {MAX_IMAGE_BYTES:,}",
                         path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                fmt = "JPEG" if im.format == "MPO" else im.format  # MPO: a multi-picture JPEG
                w, h = im.size
                if fmt not in FORMATS:
                    raise InputError(f"image format {im.format} is not PNG or JPEG", path)
                if w * h > MAX_IMAGE_PIXELS:
                    raise InputError(f"image of {w}x{h} pixels is over the limit of "
                                     f"{MAX_IMAGE_PIXELS:,} pixels", path)
                im.verify()
            with Image.open(path) as im:
                im.load()  # decodes every row: a truncated file fails here
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 -- any decoder failure is a bad file
        raise InputError(f"not a readable PNG/JPEG image ({type(exc).__name__}: {exc})",
                         path) from None
    if (width is not None and w != int(width)) or (height is not None and h != int(height)):
        raise InputError(f"image is {w}x{h} pixels, its camera expects {width}x{height}", path)
    return w, h, fmt


def _kitti_image(path, calib, name: str) -> FrameImage | None:
    """A checked KITTI image with camera 2 of ``calib`` (sized from the file); None when the
    file is absent or there is no calibration to project with."""
    if calib is None or not os.path.exists(path):
        return None
    w, h, _ = check_image(path)
    return FrameImage(kitti_camera(calib, w, h, name=name), os.path.abspath(path))


def kitti_object_image(root, stem: str, calib) -> FrameImage | None:
    """``ROOT/image_2/<stem>.png`` of a KITTI object frame, when present."""
    return _kitti_image(os.path.join(os.fspath(root), "image_2", f"{stem}.png"), calib, "image_2")


def kitti_tracking_image(root, seq: str, stem: str, calib) -> FrameImage | None:
    """``ROOT/image_02/SSSS/<stem>.png`` of a KITTI tracking frame, when present."""
    path = os.path.join(os.fspath(root), "image_02", seq, f"{stem}.png")
    return _kitti_image(path, calib, "image_2")


def _inside(base: str, rel, path, where: str) -> str:
    """The absolute path of ``rel`` under ``base``; InputError when it would leave ``base``."""
    if not isinstance(rel, str) or not rel:
        raise InputError(f"{where}: 'file' must be a file path", path)
    if os.path.isabs(rel) or rel.startswith(("/", "\\")) or ".." in rel.replace("\\", "/").split("/"):
        raise InputError(f"{where}: 'file' entry {rel!r} leaves the scene's folder; images must "
                         "lie inside it", path)
    full = os.path.normpath(os.path.join(base, rel))
    root, real = os.path.realpath(base), os.path.realpath(full)
    if real == root or os.path.commonpath([root, real]) != root:
        raise InputError(f"{where}: 'file' entry {rel!r} resolves outside the scene's folder",
                         path)
    return full


def _camera(item: dict, path, where: str) -> Camera:
    """A camera from a JSON image entry: "projection" (12) or "intrinsics" (9, K -> [K | 0])."""
    if "projection" in item and "intrinsics" in item:
        raise InputError(f"{where}: give 'projection' or 'intrinsics', not both", path)
    if "intrinsics" in item:
        k = item["intrinsics"]
        if not isinstance(k, list) or len(k) != 9:
            raise InputError(f"{where}: 'intrinsics' must be 9 numbers (3x3 K, row-major)", path)
        projection = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]
    elif "projection" in item:
        projection = item["projection"]
        if not isinstance(projection, list) or len(projection) != 12:
            raise InputError(f"{where}: 'projection' must be 12 numbers (3x4, row-major)", path)
    else:
        raise InputError(f"{where} lacks 'projection' or 'intrinsics'", path)
    missing = [k for k in ("camera", "width", "height", "cam_from_lidar") if k not in item]
    if missing:
        raise InputError(f"{where} lacks {', '.join(repr(k) for k in missing)}", path)
    tr = item["cam_from_lidar"]
    if not isinstance(tr, list) or len(tr) != 16:
        raise InputError(f"{where}: 'cam_from_lidar' must be 16 numbers (4x4, row-major)", path)
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in projection + tr):
        raise InputError(f"{where}: projection / cam_from_lidar must hold numbers only", path)
    try:
        return Camera(item["camera"], projection, tr, item["width"], item["height"])
    except InputError as exc:
        raise InputError(f"{where}: {exc.reason}", path) from None


def read_json_images(items, base: str, path, where: str) -> list[FrameImage]:
    """A frame's ``images`` list -> checked FrameImages (camera names unique in the frame)."""
    if items is None:
        return []
    if not isinstance(items, list):
        raise InputError(f"{where}: 'images' must be a list", path)
    out, names = [], set()
    for k, item in enumerate(items):
        w = f"{where} image {k}"
        if not isinstance(item, dict):
            raise InputError(f"{w} must be an object", path)
        camera = _camera(item, path, w)
        if camera.name in names:
            raise InputError(f"{w}: camera {camera.name!r} appears twice in the frame", path)
        names.add(camera.name)
        full = _inside(base, item.get("file"), path, w)
        if not os.path.isfile(full):
            raise InputError(f"{w}: missing image file {item.get('file')!r}", path)
        check_image(full, camera.width, camera.height)
        out.append(FrameImage(camera, full))
    return out


def images_to_json(images, base: str, frame_id: str) -> list[dict]:
    """A frame's images as ``images`` entries relative to ``base``; a file outside ``base`` is
    copied to ``base/images/<frame_id>_<camera><ext>`` so the written scene reads back."""
    out = []
    for image in images:
        src = os.path.abspath(image.path)
        rel = os.path.relpath(src, base)
        if rel.split(os.sep)[0] == ".." or os.path.isabs(rel):
            _, _, fmt = check_image(src)
            safe = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{frame_id}_{image.camera.name}")
            rel = os.path.join("images", safe + SUFFIX[fmt])
            os.makedirs(os.path.dirname(os.path.join(base, rel)), exist_ok=True)
            shutil.copyfile(src, os.path.join(base, rel))
        d = image.camera.to_dict()
        out.append({"camera": d["name"], "file": rel.replace(os.sep, "/"), "width": d["width"],
                    "height": d["height"], "projection": d["projection"],
                    "cam_from_lidar": d["cam_from_lidar"]})
    return out
