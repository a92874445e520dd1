"""Per-point training targets from reference boxes (KITTI has boxes, not point labels).

A point inside a labelled box takes the box's segmentation class (vehicle, pedestrian, cyclist);
everything else in camera 2's image is background. Points we cannot honestly call either are
IGNORE and never enter a loss or a score:
- points outside camera 2's image (KITTI labels only what that camera sees: unlabelled, not background),
- points inside a ``Misc`` box or a box of an unknown class (an object, but of no class we learn),
- points whose projection falls in a ``DontCare`` image region and inside no labelled box (KITTI
  marks there objects it did not annotate).
Overlapping boxes (rare, touching pedestrians) give a point the class of the smaller box.

Ground inside a box is background: points less than ``GROUND_CLEARANCE`` above the local ground
estimate (``features.local_ground``) stay background even inside a box. KITTI boxes often reach
below the road (a tracking cyclist's box holds ~25 % asphalt); labelling that asphalt "cyclist"
would teach the model to grow objects into the road, the very noise one-click cannot afford.
"""

from __future__ import annotations

import numpy as np

from sane.boxes import points_in_boxes
from sane.segmentation.base import BACKGROUND, class_id_for
from sane.segmentation.features import local_ground

IGNORE = -1
GROUND_CLEARANCE = 0.15  # metres above the local ground estimate below which a point is ground


def box_class_ids(classes) -> np.ndarray:
    """(M,) segmentation class of each box; IGNORE for Misc and for names outside the ontology."""
    ids = []
    for c in classes:
        cid = class_id_for(c)
        ids.append(IGNORE if cid == BACKGROUND else cid)
    return np.asarray(ids, dtype=np.int64)


def point_targets(
    points: np.ndarray,
    boxes: np.ndarray,
    classes,
    calib=None,
    dontcare: np.ndarray | None = None,
    inside: np.ndarray | None = None,
    ground: np.ndarray | None = None,
    ground_clearance: float = GROUND_CLEARANCE,
) -> np.ndarray:
    """(N,) int64 targets: class ids, BACKGROUND, or IGNORE (see the module docstring).

    ``calib`` (a Calibration) restricts targets to camera 2's image; None labels every point (for
    synthetic scenes that are fully annotated). ``inside`` is an optional precomputed (N, M) mask,
    ``ground`` the (N,) local ground z (computed when needed and not given).
    """
    xyz = np.asarray(points)[:, :3]
    n = xyz.shape[0]
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    target = np.full(n, BACKGROUND, dtype=np.int64)
    if b.shape[0]:
        if inside is None:
            inside = points_in_boxes(xyz, b)
        cls = box_class_ids(classes)
        # smaller boxes win overlaps: paint from the largest volume to the smallest
        order = np.argsort(-(b[:, 3] * b[:, 4] * b[:, 5]), kind="stable")
        painted = np.zeros(n, dtype=bool)
        for m in order:
            target[inside[:, m]] = cls[m]
            painted |= inside[:, m]
        if ground_clearance > 0 and painted.any():
            if ground is None:
                ground = local_ground(points)
            low = painted & (xyz[:, 2] - ground < ground_clearance)
            target[low] = BACKGROUND
    else:
        painted = np.zeros(n, dtype=bool)
    if calib is not None:
        uv, depth = calib.project(xyz)
        in_img = calib.in_image(xyz)
        target[~in_img] = IGNORE
        if dontcare is not None and len(dontcare):
            target[in_image_regions(uv, dontcare) & in_img & ~painted] = IGNORE
    return target


def in_image_regions(uv: np.ndarray, regions) -> np.ndarray:
    """(N,) mask of image positions inside any of the (K, 4) [u0, v0, u1, v1] regions (DontCare)."""
    r = np.asarray(regions, dtype=np.float64).reshape(-1, 4)
    u, v = uv[:, 0:1], uv[:, 1:2]
    return ((u >= r[:, 0]) & (u <= r[:, 2]) & (v >= r[:, 1]) & (v <= r[:, 3])).any(axis=1)


def frame_targets(frame) -> np.ndarray:
    """Targets of a ``sane.scene.Frame`` (its points, labels and calibration)."""
    lab = frame.labels
    return point_targets(frame.points, lab.boxes, lab.classes, frame.calib, lab.dontcare)


__all__ = ["IGNORE", "box_class_ids", "point_targets", "frame_targets", "in_image_regions"]
