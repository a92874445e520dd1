"""``python -m sane.bench projection --data DIR``: do projected 3D boxes land on KITTI's 2D boxes?

Checks the whole camera chain (calibration reading, box conversion to the LiDAR frame,
``sane.camera``'s projection and near-plane clipping) against an independent reference: the 2D
boxes KITTI's annotators drew in image 2 (``label_2`` columns 4..7, ``Labels.attrs["bbox2d"]``).

Protocol: every frame with a calibration and 2D boxes; objects of any class (DontCare is never a
box) that are fully visible, ``occluded == 0`` and ``truncated < 0.01``; the box's rectangle is
``Camera.box_rectangles`` of camera 2 (the frame's ``image_2`` image when it has one, else
``kitti_camera(calib)``). Error per object: the largest absolute difference, in pixels, over the
four coordinates x1, y1, x2, y2 (so every side of the rectangle is within that many pixels).
Output: ``objects``, ``median_px_error``, ``p90_px_error``, ``mean_px_error``, ``max_px_error``,
``per_class`` ({CLASS: the same}), ``frames`` (frames scored), ``not_visible`` (scored objects
whose box does not project into the image; counted, not in the errors), ``data``.
"""

from __future__ import annotations

import numpy as np

from sane.camera import kitti_camera
from sane.errors import InputError
from sane.io import load_dataset

MAX_TRUNCATION = 0.01


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="dataset folder with KITTI 2D boxes")


def frame_camera(frame):
    """Camera 2 of a frame: its ``image_2`` image's camera, else one from its calibration."""
    for image in frame.images:
        if image.camera.name == "image_2":
            return image.camera
    return kitti_camera(frame.calib)


def frame_errors(frame) -> tuple[list[str], np.ndarray, int]:
    """(classes, per-object px errors, objects not visible) of a frame's scored objects."""
    lab = frame.labels
    if frame.calib is None or not len(lab) or "bbox2d" not in lab.attrs:
        return [], np.zeros(0), 0
    a = lab.attrs
    keep = np.ones(len(lab), dtype=bool)
    if "occluded" in a:
        keep &= np.asarray(a["occluded"]) == 0
    if "truncated" in a:
        keep &= np.asarray(a["truncated"], dtype=np.float64) < MAX_TRUNCATION
    idx = np.flatnonzero(keep)
    if not idx.size:
        return [], np.zeros(0), 0
    rects = frame_camera(frame).box_rectangles(lab.boxes[idx])
    err = np.abs(rects - np.asarray(a["bbox2d"], dtype=np.float64)[idx]).max(axis=1)
    seen = np.isfinite(err)
    return [lab.classes[i] for i in idx[seen]], err[seen], int((~seen).sum())


def summarize(errors) -> dict:
    e = np.asarray(errors, dtype=np.float64)
    if not e.size:
        return {"objects": 0, "median_px_error": None, "p90_px_error": None,
                "mean_px_error": None, "max_px_error": None}
    return {"objects": int(e.size), "median_px_error": float(np.median(e)),
            "p90_px_error": float(np.percentile(e, 90)), "mean_px_error": float(e.mean()),
            "max_px_error": float(e.max())}


def evaluate(scenes) -> dict:
    classes, errors, frames, not_visible = [], [], 0, 0
    for scene in scenes:
        for frame in scene.frames:
            cls, err, hidden = frame_errors(frame)
            frames += bool(len(cls) or hidden)
            not_visible += hidden
            classes += cls
            errors.append(err)
    err = np.concatenate(errors) if errors else np.zeros(0)
    out = summarize(err)
    names = np.array(classes, dtype=object)
    out["per_class"] = {c: summarize(err[names == c]) for c in sorted(set(classes))}
    out["frames"] = frames
    out["not_visible"] = not_visible
    return out


def run(args) -> dict:
    out = evaluate(load_dataset(args.data))
    if not out["objects"] and not out["not_visible"]:
        raise InputError("no fully visible object with a KITTI 2D box and a calibration", args.data)
    out["data"] = str(args.data)
    return out
