"""Scene import: engine scenes -> Scene, Frame, ReferenceBox rows and stored files, all or nothing.

A scene is identified by a content hash of its frames (point bytes, poses, labels), so importing the
same data twice is a no-op, and a broken file stops that scene with the file and the reason, leaving no
rows and no stored files behind. Camera images are not part of that key: a scene imported before its
images were there (or before the platform read them) gets them when imported again, each frame's
missing cameras added, those it has kept (``ImportResult.images_added``).

The scene's sensor profile (``tasks.actions.sensor``) is measured from the points read, before anything
is written, and stored on the Scene row (a scene imported before profiles gets it when imported again).

Limits (settings ``SANE_MAX_POINTS_PER_FRAME``, ``SANE_MAX_POINT_FILE_BYTES``) are checked before a
point file is read whole (``import_limits`` -> ``sane.io.ReadLimits``; read folders with
``load_for_import``), and a JSON scene may name only files inside its own folder. The import checks
both again on every scene it is given (synthetic ones and folders read elsewhere included). Camera
images (``Frame.images``) are checked and stored the same way (``tasks.actions.image_import``).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from django.conf import settings
from django.core.files.storage import default_storage
from django.db import transaction

from sane.errors import InputError
from sane.io import ReadLimits, load_dataset, velo_from_imu
from sane.io.json_scene import inside_folder
from sane.payload import encode_payload
from sane.scene import Scene as EngineScene
from tasks.actions.frames import points_to_bytes, save_file
from tasks.actions.image_import import add_missing_images, check_frame_images, store_frame_images
from tasks.actions.sensor import profile_of_points
from tasks.models import DontCareRegion, Frame, Project, Proposal, ReferenceBox, Scene

LABEL_MODES = ("reference", "proposals", "ignore")


@dataclass
class ImportResult:
    scene: Scene | None
    created: bool
    name: str
    error: str = ""
    images_added: int = 0


def import_limits() -> ReadLimits:
    """The engine's read limits from the settings; a JSON scene's files must lie in its folder."""
    values = {}
    for name in ("SANE_MAX_POINTS_PER_FRAME", "SANE_MAX_POINT_FILE_BYTES"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"setting {name} must be a positive integer, not {value!r}")
        values[name] = value
    return ReadLimits(max_points=values["SANE_MAX_POINTS_PER_FRAME"],
                      max_file_bytes=values["SANE_MAX_POINT_FILE_BYTES"], json_inside_folder=True)


def load_for_import(path) -> list[EngineScene]:
    """``sane.io.load_dataset`` with the platform's limits (raises InputError)."""
    return load_dataset(path, limits=import_limits())


def _check_json_sources(scene: EngineScene) -> None:
    """A JSON scene's frames must read files inside the JSON file's folder (whoever loaded it)."""
    if scene.layout != "json" or not scene.source or not os.path.isfile(scene.source):
        return
    base = os.path.dirname(os.path.abspath(scene.source))
    for frame in scene.frames:
        if frame.source and not inside_folder(base, frame.source):
            raise InputError(f"frame {frame.frame_id!r} names {frame.source}, outside the scene's "
                             "folder; a scene may name only files inside its own folder", scene.source)


def calib_to_json(calib) -> dict | None:
    """Frame.calib: camera 2 (rect_from_velo, P2, image_size) and, when the source has it, the IMU -> LiDAR
    transform (``velo_from_imu``, 16 numbers) that an export writes back as ``Tr_imu_velo`` for the oxts."""
    if calib is None:
        return None
    out = {"rect_from_velo": np.asarray(calib.rect_from_velo).reshape(-1).tolist(),
           "P2": np.asarray(calib.P2).reshape(-1).tolist(), "image_size": list(calib.image_size)}
    try:
        out["velo_from_imu"] = np.asarray(velo_from_imu(calib), dtype=np.float64).reshape(-1).tolist()
    except InputError:
        pass  # no IMU calibration in the source: nothing to keep
    return out


def _json_folder(scene: EngineScene) -> str | None:
    """The folder a JSON scene's files (points and images) must lie in; None for the other layouts."""
    if scene.layout != "json" or not scene.source or not os.path.isfile(scene.source):
        return None
    return os.path.dirname(os.path.abspath(scene.source))


def _frame_digest(frame, points: np.ndarray) -> bytes:
    h = hashlib.sha256()
    h.update(frame.frame_id.encode())
    h.update(points_to_bytes(points))
    if frame.pose is not None:
        h.update(np.asarray(frame.pose, dtype="<f8").tobytes())
    h.update(np.asarray(frame.labels.boxes, dtype="<f8").tobytes())
    h.update("|".join(frame.labels.classes).encode())
    return h.digest()


def _validate_points(points: np.ndarray, source: str, limits: ReadLimits) -> np.ndarray:
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 4 or pts.shape[0] == 0:
        raise InputError(f"point cloud has shape {pts.shape}, expected (N>0, 4)", source)
    limits.check_points(pts.shape[0], source)
    if not np.all(np.isfinite(pts[:, :4])):
        raise InputError("point cloud contains NaN or inf", source)
    return np.ascontiguousarray(pts[:, :4], dtype=np.float32)


def import_engine_scene(project: Project, scene: EngineScene, labels: str = "reference",
                        progress: Callable[[int], None] | None = None) -> ImportResult:
    """Import one engine scene. Raises InputError (nothing stored) when a frame is broken."""
    if labels not in LABEL_MODES:
        raise InputError(f"--labels must be one of {LABEL_MODES}, not {labels!r}")
    # 1. read and validate everything before writing anything
    limits = import_limits()
    _check_json_sources(scene)
    loaded = []
    digest = hashlib.sha256(f"{scene.layout}|{scene.scene_id}|{labels}".encode())
    folder = _json_folder(scene)
    for frame in scene.frames:
        where = frame.source or f"{scene.scene_id}/{frame.frame_id}"
        points = _validate_points(frame.points, where, limits)
        images = check_frame_images(frame, where, folder)
        digest.update(_frame_digest(frame, points))
        loaded.append((frame, points, images))
        frame.drop_points()
        if progress:
            progress(1)
    if not loaded:
        raise InputError("scene has no frames with a point cloud", scene.source or scene.scene_id)
    key = digest.hexdigest()[:40]
    existing = Scene.objects.filter(project=project, source_key=key).first()
    if existing:
        if not existing.sensor_profile:  # imported before profiles: measured now, from the same points
            existing.sensor_profile = profile_of_points(points for _, points, _ in loaded)
            Scene.objects.filter(pk=existing.pk).update(sensor_profile=existing.sensor_profile)
        return ImportResult(existing, False, existing.name, images_added=add_missing_images(existing, loaded))
    sensor = profile_of_points(points for _, points, _ in loaded)  # before anything is written

    # 2. write files, then rows in one transaction; remove the files if anything fails
    written: list[str] = []
    try:
        with transaction.atomic():
            row = Scene.objects.create(
                project=project, name=_unique_name(project, scene.scene_id), source=scene.source or scene.scene_id,
                layout=scene.layout, source_key=key, has_poses=scene.has_poses, frame_count=len(loaded),
                sensor_profile=sensor,
            )
            for position, (frame, points, images) in enumerate(loaded):
                written.append(save_file(f"points/scene-{row.pk}/{position:06d}.bin", points_to_bytes(points)))
                blob, info = encode_payload(points)
                written.append(save_file(f"payloads/scene-{row.pk}/{position:06d}.sanepts.gz", blob))
                frame_row = Frame.objects.create(
                    scene=row, index=position, frame_id=frame.frame_id, timestamp=frame.timestamp,
                    pose=None if frame.pose is None else np.asarray(frame.pose).tolist(),
                    calib=calib_to_json(frame.calib), point_file=written[-2], point_count=len(points),
                    payload_file=written[-1], payload_bytes=info["bytes"],
                )
                _store_labels(frame_row, frame.labels, labels)
                store_frame_images(frame_row, position, images, written)
    except BaseException:
        for name in written:
            default_storage.delete(name)
        raise
    return ImportResult(row, True, row.name)


def _unique_name(project: Project, base: str) -> str:
    name, n = base, 2
    while Scene.objects.filter(project=project, name=name).exists():
        name, n = f"{base} ({n})", n + 1
    return name


def _store_labels(frame_row: Frame, labels, mode: str) -> None:
    if mode == "ignore" or labels is None:
        return
    if mode == "reference":
        ReferenceBox.objects.bulk_create([
            ReferenceBox(frame=frame_row, class_name=cls, track_id=int(tid), attrs=_attrs_at(labels, m),
                         **ReferenceBox.geometry_kwargs(box))
            for m, (box, cls, tid) in enumerate(zip(labels.boxes, labels.classes, labels.track_ids))
        ])
        DontCareRegion.objects.bulk_create([
            DontCareRegion(frame=frame_row, bbox2d=[float(v) for v in region]) for region in labels.dontcare
        ])
    else:  # the source's labels become automatic proposals for workers to accept or fix
        Proposal.objects.bulk_create([
            Proposal(frame=frame_row, kind=Proposal.Kind.AUTO, ordinal=m, track_key=int(tid) if tid >= 0 else None,
                     class_name=cls, score=1.0, model_name="import", model_version="import-1",
                     **Proposal.geometry_kwargs(box))
            for m, (box, cls, tid) in enumerate(zip(labels.boxes, labels.classes, labels.track_ids))
        ])


def _json_safe(value):
    """Plain JSON values: NaN and inf (which JSON has not) become None."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def _attrs_at(labels, m: int) -> dict:
    return {key: _json_safe(np.asarray(values[m]).tolist()) for key, values in labels.attrs.items()}


def import_scenes(project: Project, scenes: Iterable[EngineScene], labels: str = "reference",
                  progress: Callable[[int], None] | None = None) -> list[ImportResult]:
    """Import several scenes; a broken one is reported and skipped, the others still land."""
    results = []
    for scene in scenes:
        try:
            results.append(import_engine_scene(project, scene, labels, progress))
        except InputError as exc:
            results.append(ImportResult(None, False, scene.scene_id, str(exc)))
    return results
