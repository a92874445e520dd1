"""Reading and writing a frame's stored files (points, web payload) through Django's storage API."""

from __future__ import annotations

import numpy as np
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage

from sane.payload import encode_payload


def points_to_bytes(points: np.ndarray) -> bytes:
    return np.ascontiguousarray(points[:, :4], dtype="<f4").tobytes()


def load_frame_points(frame) -> np.ndarray:
    """The frame's stored cloud as float32 (N, 4) (``Frame.load_points``)."""
    return frame.load_points()


def context_folder(scene_id: int) -> str:
    """Where the one-click contexts of a scene's frames are stored (``annotation.contexts``)."""
    return f"contexts/scene-{scene_id}"


def delete_folder(folder: str) -> int:
    """Delete the files directly in a storage folder (a cache); returns how many."""
    try:
        _, names = default_storage.listdir(folder)
    except (FileNotFoundError, NotADirectoryError):
        return 0
    for n in names:
        default_storage.delete(f"{folder}/{n}")
    return len(names)


def save_file(name: str, payload: bytes) -> str:
    """Save under ``name`` (the storage may pick a free variant); returns the stored name."""
    return default_storage.save(name, ContentFile(payload))


def ensure_payload(frame, points: np.ndarray | None = None) -> str:
    """The frame's gzip web payload, derived once and cached in storage.

    A frame whose row records a stored payload (its name and size, written together when it was
    stored) is trusted without asking the storage: on S3 an ``exists`` is a HEAD request to the
    bucket on every points request, the round trip the signed URLs are there to save."""
    if frame.payload_file and frame.payload_bytes:
        return frame.payload_file.name
    if frame.payload_file and default_storage.exists(frame.payload_file.name):
        return frame.payload_file.name
    if points is None:
        points = load_frame_points(frame)
    blob, info = encode_payload(points)
    stem = frame.point_file.name.rsplit("/", 1)[-1].rsplit(".", 1)[0]
    frame.payload_file.name = save_file(f"payloads/scene-{frame.scene_id}/{stem}.sanepts.gz", blob)
    frame.payload_bytes = info["bytes"]
    frame.save(update_fields=["payload_file", "payload_bytes"])
    return frame.payload_file.name
