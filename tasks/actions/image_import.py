"""A frame's camera images at import: checked before anything is written, then stored beside the points.

Every image of an engine scene is checked again here, whoever read the scene (``check_image``: fully
decoded, PNG or JPEG, the camera's size; a JSON scene's images inside its own folder; camera names
unique in the frame and fit for a URL). The file's bytes are stored as read, under
``images/scene-<pk>/<position>_<camera>.png|jpg``, through the same storage as the points; the SHA-256
taken at the check is compared when the file is stored, so a file that changed in between fails the
import (which then removes everything it wrote). Images are not part of the scene's content key: the same points
imported again add the images their frames lack (``add_missing_images``).
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass

from django.core.files.storage import default_storage
from django.db import transaction

from sane.camera import Camera
from sane.errors import InputError
from sane.io.images import CONTENT_TYPES, SUFFIX, check_image
from sane.io.json_scene import inside_folder
from tasks.actions.frames import save_file
from tasks.models import Frame, FrameImage

CAMERA_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
CHUNK = 1 << 20


@dataclass
class CheckedImage:
    """An image that passed the checks: its camera, file, format and content hash."""

    camera: Camera
    path: str
    fmt: str
    sha256: str
    byte_size: int


def _sha256(path: str) -> tuple[str, int]:
    h, size = hashlib.sha256(), 0
    with open(path, "rb") as fh:
        while chunk := fh.read(CHUNK):
            h.update(chunk)
            size += len(chunk)
    return h.hexdigest(), size


def check_frame_images(frame, where: str, folder: str | None = None) -> list[CheckedImage]:
    """The engine frame's images, checked (InputError naming the file and the reason otherwise).
    ``folder``: the folder every image file must resolve inside (a JSON scene's own folder)."""
    out, names = [], set()
    for image in frame.images or []:
        camera = getattr(image, "camera", None)
        if not isinstance(camera, Camera):
            raise InputError(f"frame {frame.frame_id!r}: an image without a camera model", where)
        path = os.fspath(getattr(image, "path", "") or "")
        if not isinstance(camera.name, str) or not CAMERA_NAME.fullmatch(camera.name):
            raise InputError(f"frame {frame.frame_id!r}: camera name {camera.name!r} must be 1-64 letters, digits, "
                             "'_', '.' or '-' (starting with a letter or digit)", path or where)
        if camera.name in names:
            raise InputError(f"frame {frame.frame_id!r}: camera {camera.name!r} has two images", path or where)
        names.add(camera.name)
        if not path:
            raise InputError(f"frame {frame.frame_id!r}: image of camera {camera.name!r} names no file", where)
        if folder is not None and not inside_folder(folder, path):
            raise InputError(f"frame {frame.frame_id!r}: image {path} lies outside the scene's folder; a scene may "
                             "name only files inside its own folder", where)
        _, _, fmt = check_image(path, camera.width, camera.height)
        digest, size = _sha256(path)
        out.append(CheckedImage(camera, os.path.abspath(path), fmt, digest, size))
    return out


def add_missing_images(scene, loaded) -> int:
    """Store the checked images whose (frame, camera) the already-imported ``scene`` lacks; ``loaded``:
    (engine frame, points, checked images) per frame position, as the import read them. All or
    nothing, like an import. Returns how many were added."""
    have = set(FrameImage.objects.filter(frame__scene=scene).values_list("frame__index", "camera"))
    rows = {f.index: f for f in scene.frames.all()}
    written: list[str] = []
    added = 0
    try:
        with transaction.atomic():
            for position, (_, _, images) in enumerate(loaded):
                missing = [i for i in images if (position, i.camera.name) not in have]
                if missing and position in rows:
                    store_frame_images(rows[position], position, missing, written)
                    added += len(missing)
    except BaseException:
        for name in written:
            default_storage.delete(name)
        raise
    return added


def store_frame_images(frame_row: Frame, position: int, images: list[CheckedImage], written: list[str]) -> None:
    """Store each image's bytes as read and its row; every stored name is appended to ``written``
    at once, so a failure later in the import removes it."""
    rows = []
    for image in images:
        with open(image.path, "rb") as fh:
            data = fh.read()
        if hashlib.sha256(data).hexdigest() != image.sha256:
            raise InputError("image file changed while the scene was imported", image.path)
        name = f"images/scene-{frame_row.scene_id}/{position:06d}_{image.camera.name}{SUFFIX[image.fmt]}"
        written.append(save_file(name, data))
        d = image.camera.to_dict()
        rows.append(FrameImage(frame=frame_row, camera=image.camera.name, file=written[-1], width=d["width"],
                               height=d["height"], projection=d["projection"], cam_from_lidar=d["cam_from_lidar"],
                               content_type=CONTENT_TYPES[image.fmt], byte_size=len(data)))
    FrameImage.objects.bulk_create(rows)
