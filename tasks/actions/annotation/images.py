"""The tool's camera images: an assignment's frame image, and one-click from a pixel of it.

Access is the frame's: a frame outside the assignment's range is not found, like its points.
``image_click_at`` is one-click (the ``oneclick`` feature, the same answer, event and track size:
``engine.oneclick_answer``) seeded by the pixel's ray (``sane.oneclick.image_click``); its answer adds
``click``, the 3D point the ray chose (None when the ray met no object-like points).
"""

from __future__ import annotations

import numpy as np

from sane.errors import InputError
from sane.oneclick.image_click import image_click
from tasks.actions.annotation.assignment import frame_in_range, require_feature
from tasks.actions.annotation.engine import oneclick_answer
from tasks.actions.annotation.errors import NotFound
from tasks.actions.images import find_image
from tasks.models import Assignment, Frame, FrameImage


def image_of(frame: Frame, camera: str) -> FrameImage:
    """The frame's image of ``camera``; NotFound (404) naming the cameras it has otherwise."""
    row = find_image(frame, camera)
    if row is None:
        cameras = sorted(frame.images.values_list("camera", flat=True))
        have = f"its cameras: {', '.join(cameras)}" if cameras else "it has no camera images"
        raise NotFound(f"frame {frame.index} has no image of camera {camera!r} ({have})")
    return row


def frame_image_for(assignment: Assignment, frame_index, camera: str) -> FrameImage:
    """The image of ``camera`` on frame ``frame_index`` of the assignment (NotFound otherwise)."""
    return image_of(frame_in_range(assignment, frame_index), camera)


def clean_pixel(pixel, width: int, height: int) -> tuple[float, float]:
    """(u, v) inside [0, width) x [0, height); InputError (400) otherwise."""
    try:
        u, v = (float(x) for x in pixel)
    except (TypeError, ValueError):
        raise InputError(f"pixel must be two numbers [u, v], got {pixel!r}") from None
    if not (np.isfinite(u) and np.isfinite(v) and 0 <= u < width and 0 <= v < height):
        raise InputError(f"pixel [{u:g}, {v:g}] is outside the {width}x{height} image "
                         f"(u in [0, {width}), v in [0, {height}))")
    return u, v


def image_click_at(assignment: Assignment, frame_index, camera: str, pixel, track_id=None) -> dict:
    """One-click at what pixel ``[u, v]`` of ``camera`` shows on the frame: one-click's answer
    (``one_click_at``) plus ``click``. 403 without the ``oneclick`` feature, 404 for a frame
    outside the assignment or an unknown camera, 400 for a pixel outside the image."""
    require_feature(assignment, "oneclick", "Image click (one-click from the camera image)")
    frame = frame_in_range(assignment, frame_index)
    row = image_of(frame, camera)
    cam = row.camera_model()
    u, v = clean_pixel(pixel, cam.width, cam.height)
    out = oneclick_answer(assignment, frame, lambda ctx, prm: image_click(ctx, cam, u, v, prm), track_id=track_id,
                          record={"camera": cam.name, "pixel": [u, v]})
    click = (out.get("diagnostics") or {}).get("click")
    out["click"] = None if click is None else [float(x) for x in click]
    return out
