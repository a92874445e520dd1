"""Box geometry in the shared (M, 7) layout [x, y, z, l, w, h, yaw], vectorised over boxes.

(x, y, z) is the geometric centre in the LiDAR frame, ``l`` lies along the heading, ``yaw`` is the
rotation about +z from +x, wrapped to [-pi, pi).
"""

from __future__ import annotations

import numpy as np

from sane.errors import InputError

TWO_PI = 2.0 * np.pi


def wrap_yaw(yaw):
    """Wrap angles to [-pi, pi)."""
    return np.mod(np.asarray(yaw, dtype=np.float64) + np.pi, TWO_PI) - np.pi


def as_boxes(boxes, *, name: str = "boxes") -> np.ndarray:
    """Validate and return boxes as a float64 (M, 7) array with wrapped yaw (a copy)."""
    arr = np.array(boxes, dtype=np.float64, copy=True)
    if arr.ndim == 1 and arr.shape[0] == 7:
        arr = arr[None, :]
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 7)
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise InputError(f"{name} must have shape (M, 7), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contain NaN or inf")
    if np.any(arr[:, 3:6] < 0):
        raise InputError(f"{name} have a negative size")
    arr[:, 6] = wrap_yaw(arr[:, 6])
    return arr


def bev_corners(boxes: np.ndarray) -> np.ndarray:
    """(M, 4, 2) bird's-eye-view corners, counter-clockwise, starting front-right."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    c, s = np.cos(b[:, 6]), np.sin(b[:, 6])
    hl, hw = b[:, 3] / 2.0, b[:, 4] / 2.0
    # local corners: front-right, front-left, rear-left, rear-right (counter-clockwise)
    lx = np.stack([hl, hl, -hl, -hl], axis=1)
    ly = np.stack([-hw, hw, hw, -hw], axis=1)
    x = b[:, 0:1] + lx * c[:, None] - ly * s[:, None]
    y = b[:, 1:2] + lx * s[:, None] + ly * c[:, None]
    return np.stack([x, y], axis=2)


def corners_3d(boxes: np.ndarray) -> np.ndarray:
    """(M, 8, 3) corners: the four bottom corners (as ``bev_corners``) then the four top ones."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    bev = bev_corners(b)
    zb = (b[:, 2] - b[:, 5] / 2.0)[:, None, None]
    zt = (b[:, 2] + b[:, 5] / 2.0)[:, None, None]
    bottom = np.concatenate([bev, np.broadcast_to(zb, bev.shape[:2] + (1,))], axis=2)
    top = np.concatenate([bev, np.broadcast_to(zt, bev.shape[:2] + (1,))], axis=2)
    return np.concatenate([bottom, top], axis=1)


def to_box_frame(xyz: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Points (N, >=3) expressed in one box's local frame (origin at its centre, x along l)."""
    p = np.asarray(xyz, dtype=np.float64)[:, :3] - box[:3]
    c, s = np.cos(box[6]), np.sin(box[6])
    return np.stack([p[:, 0] * c + p[:, 1] * s, -p[:, 0] * s + p[:, 1] * c, p[:, 2]], axis=1)


def points_in_box(xyz: np.ndarray, box, margin: float = 0.0) -> np.ndarray:
    """(N,) mask of the points inside one box (bounds inclusive), optionally enlarged by margin."""
    box = np.asarray(box, dtype=np.float64).reshape(7)
    local = to_box_frame(xyz, box)
    half = box[3:6] / 2.0 + margin
    return np.all(np.abs(local) <= half, axis=1)


def points_in_boxes(xyz: np.ndarray, boxes, margin: float = 0.0) -> np.ndarray:
    """(N, M) mask: point n lies inside box m. Boxes are first tested on a bounding circle crop."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    p = np.asarray(xyz, dtype=np.float64)[:, :3]
    out = np.zeros((p.shape[0], b.shape[0]), dtype=bool)
    if p.shape[0] == 0 or b.shape[0] == 0:
        return out
    radius = np.hypot(b[:, 3], b[:, 4]) / 2.0 + margin
    for m in range(b.shape[0]):
        near = np.flatnonzero(
            (np.abs(p[:, 0] - b[m, 0]) <= radius[m]) & (np.abs(p[:, 1] - b[m, 1]) <= radius[m])
        )
        if near.size:
            out[near, m] = points_in_box(p[near], b[m], margin)
    return out


def enlarge_boxes(boxes, margin) -> np.ndarray:
    """Boxes grown by ``margin`` metres on every side (a scalar or per-axis (3,) l, w, h)."""
    b = np.array(boxes, dtype=np.float64).reshape(-1, 7)
    b[:, 3:6] = np.maximum(b[:, 3:6] + 2.0 * np.asarray(margin, dtype=np.float64), 0.0)
    return b


def rotation_z(yaw: float) -> np.ndarray:
    """3x3 rotation about +z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform_boxes(boxes, transform: np.ndarray) -> np.ndarray:
    """Apply a rigid 4x4 transform (assumed to rotate about z only, as poses nearly do) to boxes."""
    b = np.array(boxes, dtype=np.float64).reshape(-1, 7)
    t = np.asarray(transform, dtype=np.float64)
    b[:, :3] = b[:, :3] @ t[:3, :3].T + t[:3, 3]
    b[:, 6] = wrap_yaw(b[:, 6] + np.arctan2(t[1, 0], t[0, 0]))
    return b


# --- KITTI camera labels <-> LiDAR boxes --------------------------------------------------------
# A KITTI label gives, in rectified camera-2 coordinates (x right, y down, z forward), the bottom
# centre of the box, its size (h, w, l) and ``ry``, the rotation about the camera y axis. The
# conversion uses the 4x4 matrix rect_from_velo = R_rect . Tr_velo_cam. Yaw is converted by a
# constant offset derived from that matrix (the camera heading of the LiDAR x axis), which makes the
# two directions exact inverses of each other even when the calibration is slightly tilted.


def _heading_offset(rect_from_velo: np.ndarray) -> float:
    v = rect_from_velo[:3, :3] @ np.array([1.0, 0.0, 0.0])
    return float(np.arctan2(-v[2], v[0]))


def kitti_camera_to_lidar(location, dimensions_hwl, ry, rect_from_velo) -> np.ndarray:
    """KITTI camera labels (M,3 bottom centres; M,3 h,w,l; M ry) -> (M, 7) LiDAR boxes."""
    loc = np.asarray(location, dtype=np.float64).reshape(-1, 3)
    hwl = np.asarray(dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    ry = np.asarray(ry, dtype=np.float64).reshape(-1)
    t = np.asarray(rect_from_velo, dtype=np.float64)
    centre_cam = loc.copy()
    centre_cam[:, 1] -= hwl[:, 0] / 2.0  # camera y points down: the centre is above the bottom
    velo_from_rect = np.linalg.inv(t)
    centre = centre_cam @ velo_from_rect[:3, :3].T + velo_from_rect[:3, 3]
    yaw = wrap_yaw(_heading_offset(t) - ry)
    return np.column_stack([centre, hwl[:, 2], hwl[:, 1], hwl[:, 0], yaw])


def lidar_to_kitti_camera(boxes, rect_from_velo):
    """(M, 7) LiDAR boxes -> (bottom centres (M,3), h,w,l (M,3), ry (M,)) in KITTI camera terms."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    t = np.asarray(rect_from_velo, dtype=np.float64)
    centre_cam = b[:, :3] @ t[:3, :3].T + t[:3, 3]
    loc = centre_cam.copy()
    loc[:, 1] += b[:, 5] / 2.0
    hwl = np.column_stack([b[:, 5], b[:, 4], b[:, 3]])
    ry = wrap_yaw(_heading_offset(t) - b[:, 6])
    return loc, hwl, ry
