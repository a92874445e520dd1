"""The evaluation protocol shared by the benchmarks, QA and reports (docs/architecture.md, "Evaluation protocol").

Kept in one place so one-click, segmentation and tracking score objects the same way the paper did:
BEV IoU, mean and STD over IoU > 0, recall at 0.5 and 0.7 over all scored objects.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import points_in_box, points_in_boxes, to_box_frame
from sane.scene import SCORED_CLASSES, VEHICLE_CLASSES
from sane.segmentation.targets import in_image_regions

CLICK_MIN_HEIGHT_ABOVE_BOTTOM = 0.3  # metres: the simulated click ignores the lowest 30 cm


def class_group(cls: str) -> str:
    """The coarse group a class is reported under besides its own name."""
    if cls in VEHICLE_CLASSES:
        return "vehicle"
    return cls


def scored_objects(points: np.ndarray, boxes: np.ndarray, classes, min_points: int = 20):
    """Indices of the reference boxes that are scored, and the (N, M) inside mask of all boxes."""
    inside = points_in_boxes(points[:, :3], boxes)
    counts = inside.sum(axis=0)
    keep = [
        m
        for m, cls in enumerate(classes)
        if cls in SCORED_CLASSES and counts[m] >= min_points
    ]
    return np.asarray(keep, dtype=np.int64), inside


def simulated_click(points: np.ndarray, box: np.ndarray, inside_mask: np.ndarray | None = None):
    """The point inside the box, above its bottom + 0.3 m, closest to the box centre in BEV.

    Returns the (3,) click position, or None when no point qualifies.
    """
    if inside_mask is None:
        inside_mask = points_in_box(points[:, :3], box)
    idx = np.flatnonzero(inside_mask)
    if idx.size == 0:
        return None
    local = to_box_frame(points[idx, :3], box)
    high = local[:, 2] >= -box[5] / 2.0 + CLICK_MIN_HEIGHT_ABOVE_BOTTOM
    if not np.any(high):
        return None
    idx, local = idx[high], local[high]
    best = idx[np.argmin(local[:, 0] ** 2 + local[:, 1] ** 2)]
    return points[best, :3].astype(np.float64)


def range_band(r: float, edges) -> str:
    """The name of the band of ``edges`` (ascending metres) that range ``r`` falls in: "0-10", ..., "40+"."""
    lo = 0
    for hi in edges:
        if r < hi:
            return f"{lo:g}-{hi:g}"
        lo = hi
    return f"{lo:g}+"


def summarize_ious(ious) -> dict:
    """mean/std over IoU > 0 (the paper's rule), recall over every scored object."""
    a = np.asarray(ious, dtype=np.float64).reshape(-1)
    n = int(a.size)
    pos = a[a > 0]
    return {
        "objects": n,
        "mean_iou": float(pos.mean()) if pos.size else 0.0,
        "std_iou": float(pos.std()) if pos.size else 0.0,
        "recall_50": float(np.mean(a >= 0.5)) if n else 0.0,
        "recall_70": float(np.mean(a >= 0.7)) if n else 0.0,
    }


def per_class_summary(ious, classes) -> dict:
    """``summarize_ious`` per class name, plus the ``vehicle`` group (Car, Van, Truck together)."""
    a = np.asarray(ious, dtype=np.float64)
    classes = list(classes)
    out = {}
    for cls in sorted(set(classes)):
        out[cls] = summarize_ious(a[[c == cls for c in classes]])
    vehicles = [class_group(c) == "vehicle" for c in classes]
    if any(vehicles):
        out["vehicle"] = summarize_ious(a[vehicles])
    return out


def percentile_ms(seconds, q: float) -> float:
    s = np.asarray(seconds, dtype=np.float64)
    return float(np.percentile(s, q) * 1000.0) if s.size else 0.0


def evaluable(frame, boxes: np.ndarray, counts: np.ndarray, min_points: int) -> np.ndarray:
    """Mask of the proposals the tool could show and KITTI's labels can judge."""
    keep = counts >= min_points
    if frame.calib is None or not len(boxes):
        return keep
    centres = boxes[:, :3]
    keep &= frame.calib.in_image(centres)
    if len(frame.labels.dontcare):
        keep &= ~in_image_regions(frame.calib.project(centres)[0], frame.labels.dontcare)
    return keep
