"""Export of a project's accepted labels: KITTI tracking ``label_02``, KITTI object ``label_2``, JSON.

A task's labels are the accepted boxes of its latest QA report (``tasks.qa.task_result``); a task is
exported once the reviewer accepted something or finished the review, and then every frame of its
range is written (a frame with no accepted box gets an empty label file). Track ids are made unique
per scene: a task's consensus tracks continue the previous task's tracks where their boxes overlap
across the boundary (in world coordinates when the frames have poses), other tracks get new ids.

Layouts written under OUT:
  kitti-tracking  label_02/SSSS.txt, calib/SSSS.txt (tracking devkit keys), scenes.csv
  kitti-object    label_2/NNNNNN.txt, calib/NNNNNN.txt (object benchmark keys), frames.csv
  json            SCENE.json (``sane-scene``) with the points under points/SCENE/ (or, with
                  link_points, referring to the stored point files when storage is local) and the
                  frames' camera images under images/SCENE/ (its ``images`` lists)
Scene and frame numbers keep the source's own (``0006``, ``000042``) when they are numbers and
unique; otherwise they are numbered in order and the CSV maps them back.
Everything is read and checked before the first file is written. A whole-project KITTI export skips the
scenes KITTI files cannot be written for (no camera calibration) and lists them in the summary's ``skipped``.
The calib files keep the IMU -> LiDAR transform (``Tr_imu_velo``) when it was imported, so an export put
beside its velodyne/ and oxts/ re-imports with the same poses. A frame imported with camera images but no
KITTI calibration (a JSON scene) gets its camera's: P2 its projection, Tr_velo_to_cam its cam_from_lidar.
"""

from __future__ import annotations

import csv
import functools
import io
import os
import re
import tempfile
import zipfile
from dataclasses import dataclass, field

import numpy as np
from django.core.files.storage import default_storage

from sane.boxes import transform_boxes
from sane.errors import InputError
from sane.io import write_json_scene, write_kitti_object_labels, write_kitti_tracking_labels
from sane.io.files import atomic_write
from sane.qa import match_boxes
from sane.scene import Calibration, Labels
from sane.scene import Frame as EngineFrame
from sane.scene import FrameImage as EngineFrameImage
from sane.scene import Scene as EngineScene
from tasks.actions.frames import load_frame_points
from tasks.models import DontCareRegion, Frame, Project, Scene
from tasks.qa import reviewed_tasks

FORMATS = ("kitti-object", "kitti-tracking", "json")
LINK_IOU = 0.3  # a track crosses a task boundary when its boxes overlap this much


def _image_calibration(frame: Frame) -> Calibration | None:
    """A frame without an imported calibration but with camera images (a JSON scene): the camera
    ``image_2`` (else the first by name) as KITTI's camera 2: P2 = its projection, R0_rect = I,
    Tr_velo_to_cam = its cam_from_lidar, image size = its size."""
    rows = sorted(frame.images.all(), key=lambda r: (r.camera != "image_2", r.camera))
    if not rows:
        return None
    try:
        cam = rows[0].camera_model()
    except InputError as exc:
        raise InputError(f"frame {frame} has a malformed camera {rows[0].camera!r} ({exc.reason})") from None
    return Calibration(cam.cam_from_lidar.copy(), cam.projection.copy(), (cam.width, cam.height))


def calibration_of(frame: Frame) -> Calibration | None:
    """Frame.calib JSON {rect_from_velo (16), P2 (12), image_size[, velo_from_imu (16)]} -> Calibration
    (the IMU -> LiDAR transform, when imported, as ``extra["Tr_imu_velo"]``); a frame imported without
    one but with camera images gets its camera's (``_image_calibration``)."""
    c = frame.calib
    if not c:
        return _image_calibration(frame)
    try:
        rect = np.asarray(c["rect_from_velo"], dtype=np.float64).reshape(4, 4)
        p2 = np.asarray(c["P2"], dtype=np.float64).reshape(3, 4)
        size = tuple(int(v) for v in c.get("image_size") or (1242, 375))
        extra = {}
        if c.get("velo_from_imu") is not None:
            extra["Tr_imu_velo"] = np.asarray(c["velo_from_imu"], dtype=np.float64).reshape(4, 4)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"frame {frame} has a malformed calibration ({exc})") from None
    return Calibration(rect, p2, size, extra=extra)


@dataclass
class SceneLabels:
    """The exported frames of one scene: frame rows and their labels (scene-wide track ids)."""

    scene: Scene
    frames: list[Frame] = field(default_factory=list)
    labels: dict[int, Labels] = field(default_factory=dict)  # frame index -> Labels

    @property
    def boxes(self) -> int:
        return sum(len(v) for v in self.labels.values())


def _world(boxes: np.ndarray, frame: Frame) -> np.ndarray:
    pose = frame.pose_array()
    return boxes if pose is None else transform_boxes(boxes, pose)


def scene_labels(scene: Scene) -> SceneLabels:
    """Accepted labels of a scene, frame by frame, with track ids unique in the scene."""
    out = SceneLabels(scene)
    frames = {f.index: f for f in scene.frames.all()}
    dontcare: dict[int, list] = {}
    for region in DontCareRegion.objects.filter(frame__scene=scene).select_related("frame"):
        dontcare.setdefault(region.frame.index, []).append(region.bbox2d)
    next_id = 0
    prev_task, prev_last = None, None  # previous task and its last frame's (ids, boxes)
    for task, accepted in reviewed_tasks(scene):
        by_frame: dict[int, list] = {}
        for cb in accepted:
            by_frame.setdefault(cb.frame.index, []).append(cb)
        mapping: dict[int, int] = {}
        first = by_frame.get(task.frame_start, [])
        if prev_task is not None and prev_task.frame_end + 1 == task.frame_start and prev_last and first:
            ids, boxes = prev_last
            mine = np.array([cb.as_array() for cb in first])
            m = match_boxes(_world(boxes, frames[prev_task.frame_end]), _world(mine, frames[task.frame_start]),
                            LINK_IOU)
            for r, c in zip(m.rows, m.cols):
                if first[c].track_id >= 0:
                    mapping.setdefault(first[c].track_id, int(ids[r]))
        last_ids, last_boxes = [], []
        for index in range(task.frame_start, task.frame_end + 1):
            if index not in frames:
                continue
            rows = by_frame.get(index, [])
            tids = []
            for cb in rows:
                if cb.track_id < 0:  # a reviewer's box without a track: a track of its own
                    tids.append(next_id)
                    next_id += 1
                    continue
                if cb.track_id not in mapping:
                    mapping[cb.track_id] = next_id
                    next_id += 1
                tids.append(mapping[cb.track_id])
            next_id = max([next_id] + [t + 1 for t in tids])
            boxes = np.array([cb.as_array() for cb in rows]).reshape(-1, 7)
            labels = Labels(boxes, [cb.class_name for cb in rows], np.array(tids, dtype=np.int64))
            labels.dontcare = np.asarray(dontcare.get(index, []), dtype=np.float64).reshape(-1, 4)
            out.frames.append(frames[index])
            out.labels[index] = labels
            last_ids, last_boxes = tids, boxes
        prev_task, prev_last = task, (last_ids, last_boxes)
    return out


def _numeric_unique(names) -> bool:
    names = list(names)
    return all(str(n).isdigit() for n in names) and len({int(n) for n in names}) == len(names)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "scene"


def _check_kitti(sl: SceneLabels) -> dict[int, Calibration]:
    calibs = {}
    for frame in sl.frames:
        calib = calibration_of(frame)
        if calib is None:
            raise InputError(f"frame {frame} has no camera calibration: KITTI labels cannot be written "
                             "(export as json instead)")
        for cls in sl.labels[frame.index].classes:
            if not cls or any(ch.isspace() for ch in cls) or cls == "DontCare":
                raise InputError(f"class name {cls!r} cannot be written to a KITTI file")
        calibs[frame.index] = calib
    return calibs


def _calib_text(calib: Calibration, tracking: bool) -> str:
    """A calib file the engine's reader reads back to the same rect_from_velo and P2
    (R_rect is the identity, Tr_velo_cam carries the whole rect_from_velo)."""
    fmt = lambda values: " ".join(f"{float(v):.12e}" for v in np.asarray(values).reshape(-1))  # noqa: E731
    p2, velo = calib.P2, calib.rect_from_velo[:3, :4]
    imu = calib.extra.get("Tr_imu_velo")  # IMU -> LiDAR, so the export re-imports with its oxts
    if tracking:
        lines = [f"P{k} {fmt(p2)}" for k in range(4)] + [f"R_rect {fmt(np.eye(3))}", f"Tr_velo_cam {fmt(velo)}"]
        if imu is not None:
            lines.append(f"Tr_imu_velo {fmt(np.asarray(imu)[:3, :4])}")
    else:
        lines = [f"P{k}: {fmt(p2)}" for k in range(4)] + [f"R0_rect: {fmt(np.eye(3))}",
                                                          f"Tr_velo_to_cam: {fmt(velo)}"]
        if imu is not None:
            lines.append(f"Tr_imu_to_velo: {fmt(np.asarray(imu)[:3, :4])}")
    return "\n".join(lines) + "\n"


def _kitti_plans(exported: list[SceneLabels], summary: dict, whole_project: bool) -> list:
    """(scene labels, calibrations) of every scene KITTI files can be written for. A whole-project export
    skips a scene that cannot be written (no camera calibration, a class name KITTI cannot hold) and lists
    it under ``summary["skipped"]``; scenes asked for by name must all be written, or nothing is."""
    plans = []
    for sl in exported:
        try:
            plans.append((sl, _check_kitti(sl)))
        except InputError as exc:
            if not whole_project:
                raise
            summary["skipped"].append({"scene": sl.scene.name, "scene_id": sl.scene.pk, "reason": str(exc)})
    if exported and not plans:
        raise InputError("no scene can be written as KITTI: " + "; ".join(
            f"{s['scene']}: {s['reason']}" for s in summary["skipped"]))
    return plans


def _csv_text(head, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    w.writerows(rows)
    return buf.getvalue()


def _scenes(project: Project, scenes=None) -> list[SceneLabels]:
    qs = project.scenes.order_by("name") if scenes is None else scenes
    return [sl for sl in (scene_labels(s) for s in qs) if sl.frames]


def export_project(project: Project, fmt: str, out_dir, scenes=None, link_points: bool = False) -> dict:
    """Write the project's accepted labels under ``out_dir``; returns what was written."""
    if fmt not in FORMATS:
        raise InputError(f"format must be one of {FORMATS}, not {fmt!r}")
    out_dir = os.fspath(out_dir)
    exported = _scenes(project, scenes)
    summary = {"project": project.name, "format": fmt, "out": out_dir, "scenes": [], "frames": 0, "boxes": 0,
               "files": [], "skipped": []}
    if fmt in ("kitti-tracking", "kitti-object"):
        plans = _kitti_plans(exported, summary, whole_project=scenes is None)
        exported = [sl for sl, _ in plans]
    if fmt == "kitti-tracking":
        names = [sl.scene.name for sl in exported]
        use_names = _numeric_unique(names) and all(len(n) <= 4 for n in names)
        rows = []
        for n, (sl, calibs) in enumerate(plans):
            seq = f"{int(sl.scene.name):04d}" if use_names else f"{n:04d}"
            keep_ids = _numeric_unique(f.frame_id for f in sl.frames)
            number = {f.index: int(f.frame_id) if keep_ids else f.index for f in sl.frames}
            first = calibs[sl.frames[0].index]
            path = os.path.join(out_dir, "label_02", f"{seq}.txt")
            os.makedirs(os.path.dirname(path), exist_ok=True)
            write_kitti_tracking_labels(path, [(number[i], lab) for i, lab in sl.labels.items()], first)
            cpath = os.path.join(out_dir, "calib", f"{seq}.txt")
            os.makedirs(os.path.dirname(cpath), exist_ok=True)
            atomic_write(cpath, _calib_text(first, tracking=True))
            summary["files"] += [path, cpath]
            rows.append([seq, sl.scene.name, sl.scene.pk, len(sl.frames), sl.boxes])
            summary["scenes"].append({"scene": sl.scene.name, "sequence": seq, "frames": len(sl.frames),
                                      "boxes": sl.boxes, "frame_numbers": {str(k): v for k, v in number.items()}})
        _write_index(out_dir, "scenes.csv", ["sequence", "scene", "scene_id", "frames", "boxes"], rows, summary)
    elif fmt == "kitti-object":
        all_frames = [f for sl, _ in plans for f in sl.frames]
        keep_ids = _numeric_unique(f.frame_id for f in all_frames)
        rows, n = [], 0
        for sl, calibs in plans:
            for frame in sl.frames:
                name = f"{int(frame.frame_id):06d}" if keep_ids else f"{n:06d}"
                n += 1
                path = os.path.join(out_dir, "label_2", f"{name}.txt")
                cpath = os.path.join(out_dir, "calib", f"{name}.txt")
                os.makedirs(os.path.dirname(path), exist_ok=True)
                os.makedirs(os.path.dirname(cpath), exist_ok=True)
                write_kitti_object_labels(path, sl.labels[frame.index], calibs[frame.index])
                atomic_write(cpath, _calib_text(calibs[frame.index], tracking=False))
                summary["files"] += [path, cpath]
                rows.append([name, sl.scene.name, sl.scene.pk, frame.index, frame.frame_id,
                             len(sl.labels[frame.index])])
            summary["scenes"].append({"scene": sl.scene.name, "frames": len(sl.frames), "boxes": sl.boxes})
        _write_index(out_dir, "frames.csv", ["file", "scene", "scene_id", "frame_index", "frame_id", "boxes"], rows,
                     summary)
    else:
        slugs: dict[str, int] = {}
        for sl in exported:
            slug = _slug(sl.scene.name)
            slugs[slug] = slugs.get(slug, 0) + 1
            if slugs[slug] > 1:
                slug = f"{slug}-{slugs[slug]}"
            source = {}
            if link_points:
                try:
                    source = {f.index: default_storage.path(f.point_file.name) for f in sl.frames}
                except NotImplementedError:
                    raise InputError("link_points needs local storage; export with the points instead") from None
            frames = [EngineFrame(sl.scene.name, f.index, f.frame_id, functools.partial(load_frame_points, f),
                                  labels=sl.labels[f.index], pose=f.pose_array(), timestamp=f.timestamp,
                                  calib=calibration_of(f) if f.calib else None, source=source.get(f.index, ""),
                                  images=_json_images(f, os.path.join(out_dir, "images", slug)))
                      for f in sl.frames]
            engine = EngineScene(sl.scene.name, sl.scene.layout, frames, source=sl.scene.source)
            os.makedirs(out_dir, exist_ok=True)
            path = os.path.join(out_dir, f"{slug}.json")
            write_json_scene(path, engine, points_dir=None if link_points else os.path.join(out_dir, "points", slug))
            summary["files"].append(path)
            summary["scenes"].append({"scene": sl.scene.name, "file": f"{slug}.json", "frames": len(sl.frames),
                                      "boxes": sl.boxes})
    if summary["skipped"]:  # listed beside the files too, so a zip or a folder says what is missing
        _write_index(out_dir, "skipped.csv", ["scene", "scene_id", "reason"],
                     [[s["scene"], s["scene_id"], s["reason"]] for s in summary["skipped"]], summary)
    summary["frames"] = sum(s["frames"] for s in summary["scenes"])
    summary["boxes"] = sum(s["boxes"] for s in summary["scenes"])
    return summary


def _json_images(frame: Frame, folder: str) -> list[EngineFrameImage]:
    """The frame's stored images written under ``folder`` (``FRAMEID_CAMERA.png|jpg``), for the JSON
    scene to name (relative to its own folder)."""
    out = []
    for row in sorted(frame.images.all(), key=lambda r: r.camera):
        ext = ".jpg" if row.content_type == "image/jpeg" else ".png"
        path = os.path.join(folder, f"{_slug(frame.frame_id)}_{row.camera}{ext}")
        os.makedirs(folder, exist_ok=True)
        with default_storage.open(row.file.name, "rb") as fh:
            atomic_write(path, fh.read())
        out.append(EngineFrameImage(row.camera_model(), path))
    return out


def _write_index(out_dir: str, name: str, head, rows, summary) -> None:
    if not rows:
        return
    path = os.path.join(out_dir, name)
    atomic_write(path, _csv_text(head, rows))
    summary["files"].append(path)


def export_zip(project: Project, fmt: str, scenes=None) -> tuple[bytes, dict]:
    """The export as a zip archive (for the admin's download)."""
    with tempfile.TemporaryDirectory(prefix="sane-export-") as tmp:
        summary = export_project(project, fmt, tmp, scenes=scenes)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for root, _, files in os.walk(tmp):
                for name in sorted(files):
                    full = os.path.join(root, name)
                    zf.write(full, os.path.relpath(full, tmp))
        summary["files"] = [os.path.relpath(p, tmp) for p in summary["files"]]
        summary["out"] = None
        return buf.getvalue(), summary
