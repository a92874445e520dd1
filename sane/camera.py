"""A pinhole camera next to the LiDAR: projects points and boxes into its image, casts pixel rays.

``projection`` (3x4) maps camera coordinates to homogeneous pixels, ``cam_from_lidar`` (4x4) maps the
LiDAR frame to those camera coordinates (the rectified camera for KITTI), so a LiDAR point ``x``
lands at ``h = projection @ cam_from_lidar @ [x, 1]``, pixel ``h[:2] / h[2]``. The depth reported
everywhere is ``h[2]``: the distance along the optical axis in the projecting camera's own frame
(for KITTI's ``P2 = K [I | t]`` that is the rectified z plus camera 2's small offset, exactly what
``Calibration.project`` returns). Box edges are clipped to depth >= ``NEAR`` before dividing, so a
box straddling the camera never projects to the far side of the image. The browser's
``static/common/camera.js`` does the same math.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import as_boxes, corners_3d
from sane.errors import InputError

NEAR = 0.1  # metres: the near plane for clipping

# the 12 cuboid edges over ``corners_3d``'s order (4 bottom corners, then the 4 top ones)
EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0],
                  [4, 5], [5, 6], [6, 7], [7, 4],
                  [0, 4], [1, 5], [2, 6], [3, 7]])


def _matrix(value, shape, what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise InputError(f"camera {what} must be numbers") from None
    if arr.size != shape[0] * shape[1]:
        raise InputError(f"camera {what} needs {shape[0] * shape[1]} numbers, got {arr.size}")
    if not np.isfinite(arr).all():
        raise InputError(f"camera {what} holds NaN or inf")
    return arr.reshape(shape)


def _size(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)):
        raise InputError(f"camera {what} must be a positive integer, got {value!r}")
    if not np.isfinite(value) or value != int(value) or int(value) <= 0:
        raise InputError(f"camera {what} must be a positive integer, got {value!r}")
    return int(value)


def _xyz(xyz) -> np.ndarray:
    arr = np.asarray(xyz)
    if arr.ndim == 1:
        arr = arr.reshape(0, 3) if arr.size == 0 else arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(f"points must have shape (N, 3+), got {arr.shape}")
    try:
        out = arr[:, :3].astype(np.float64)
    except (TypeError, ValueError):
        raise InputError("points must be numbers") from None
    if not np.isfinite(out).all():
        raise InputError("points hold NaN or inf")
    return out


@dataclass(frozen=True, eq=False)
class Camera:
    """One camera: its name, 3x4 projection, 4x4 cam_from_lidar and image size in pixels."""

    name: str
    projection: np.ndarray
    cam_from_lidar: np.ndarray
    width: int
    height: int

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"camera name must be a non-empty string, got {self.name!r}")
        proj = _matrix(self.projection, (3, 4), "projection")
        tr = _matrix(self.cam_from_lidar, (4, 4), "cam_from_lidar")
        if not np.allclose(tr[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise InputError("camera cam_from_lidar's last row must be [0, 0, 0, 1]")
        full = proj @ tr
        if abs(np.linalg.det(full[:, :3])) < 1e-12:
            raise InputError("camera projection @ cam_from_lidar is degenerate (no pixel rays)")
        object.__setattr__(self, "projection", proj)
        object.__setattr__(self, "cam_from_lidar", tr)
        object.__setattr__(self, "width", _size(self.width, "width"))
        object.__setattr__(self, "height", _size(self.height, "height"))
        object.__setattr__(self, "_full", full)  # (3, 4): LiDAR point -> homogeneous pixel

    # --- points ---------------------------------------------------------------------------------

    def _homogeneous(self, xyz: np.ndarray) -> np.ndarray:
        return xyz @ self._full[:, :3].T + self._full[:, 3]

    def project_points(self, xyz) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixel coordinates and (N,) depth; pixels are NaN/inf where depth is 0."""
        h = self._homogeneous(_xyz(xyz))
        depth = h[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h[:, :2] / depth[:, None]
        return uv, depth

    def visible_points(self, xyz) -> np.ndarray:
        """(N,) mask: in front of the near plane and inside the image."""
        uv, depth = self.project_points(xyz)
        with np.errstate(invalid="ignore"):
            return ((depth > NEAR) & (uv[:, 0] >= 0) & (uv[:, 0] < self.width)
                    & (uv[:, 1] >= 0) & (uv[:, 1] < self.height))

    # --- boxes ----------------------------------------------------------------------------------

    def _clipped_edges(self, boxes) -> tuple[np.ndarray, np.ndarray]:
        """(M, 12, 2, 2) pixel segments clipped to depth >= NEAR, and the (M, 12) kept mask.

        The projection is linear in homogeneous coordinates, so clipping there (before the
        divide) is clipping the 3D segment at the near plane.
        """
        b = as_boxes(boxes)
        h = self._homogeneous(corners_3d(b).reshape(-1, 3)).reshape(-1, 8, 3)
        a, c = h[:, EDGES[:, 0]], h[:, EDGES[:, 1]]  # (M, 12, 3) each end
        wa, wc = a[..., 2], c[..., 2]
        keep = (wa >= NEAR) | (wc >= NEAR)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(keep & ((wa < NEAR) | (wc < NEAR)), (NEAR - wa) / (wc - wa), 0.0)
        cut = a + t[..., None] * (c - a)
        a = np.where((wa < NEAR)[..., None], cut, a)
        c = np.where((wc < NEAR)[..., None], cut, c)
        seg = np.stack([a, c], axis=2)  # (M, 12, 2, 3)
        w = np.where(keep[..., None], seg[..., 2], 1.0)
        uv = seg[..., :2] / w[..., None]
        return uv, keep

    def box_edges(self, boxes) -> list[np.ndarray]:
        """Per box, the (E, 2, 2) pixel segments [[u0, v0], [u1, v1]] of its edges in front of
        the near plane (E = 0 when the box is behind). Not clamped to the image."""
        uv, keep = self._clipped_edges(boxes)
        return [uv[m][keep[m]] for m in range(uv.shape[0])]

    def _raw_rectangles(self, boxes) -> np.ndarray:
        """(M, 4) bounds of the clipped edges, unclamped; NaN where no edge is in front."""
        uv, keep = self._clipped_edges(boxes)
        pts = np.where(keep[..., None, None], uv, np.nan).reshape(uv.shape[0], 24, 2)
        out = np.full((uv.shape[0], 4), np.nan)
        seen = keep.any(axis=1)
        if seen.any():
            p = pts[seen]
            out[seen] = np.concatenate([np.nanmin(p, axis=1), np.nanmax(p, axis=1)], axis=1)
        return out

    def box_rectangles(self, boxes) -> np.ndarray:
        """(M, 4) x1, y1, x2, y2 of each clipped projected cuboid clamped to [0, width] x
        [0, height]; a NaN row for a box behind the camera or wholly outside the image."""
        raw = self._raw_rectangles(boxes)
        out = raw.copy()
        out[:, [0, 2]] = np.clip(raw[:, [0, 2]], 0.0, self.width)
        out[:, [1, 3]] = np.clip(raw[:, [1, 3]], 0.0, self.height)
        with np.errstate(invalid="ignore"):
            outside = ~((raw[:, 0] <= self.width) & (raw[:, 2] >= 0)
                        & (raw[:, 1] <= self.height) & (raw[:, 3] >= 0))
        out[outside] = np.nan
        return out

    def sees(self, boxes) -> np.ndarray:
        """(M,) share of each clipped projected rectangle's area inside the image, 0 when not
        seen (or of zero area): picks the camera that shows a box best."""
        raw = self._raw_rectangles(boxes)
        clamped = self.box_rectangles(boxes)
        area = (raw[:, 2] - raw[:, 0]) * (raw[:, 3] - raw[:, 1])
        inside = (clamped[:, 2] - clamped[:, 0]) * (clamped[:, 3] - clamped[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            share = inside / area
        return np.where(np.isfinite(share) & (area > 0), np.clip(share, 0.0, 1.0), 0.0)

    # --- rays -----------------------------------------------------------------------------------

    def pixel_ray(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """The ray through pixel (u, v): LiDAR-frame origin (the camera centre, (3,)) and unit
        direction (3,) pointing forward (depth grows along it)."""
        try:
            uv = np.array([float(u), float(v)])
        except (TypeError, ValueError):
            raise InputError(f"pixel must be two numbers, got {(u, v)!r}") from None
        if not np.isfinite(uv).all():
            raise InputError("pixel holds NaN or inf")
        inv = np.linalg.inv(self._full[:, :3])
        origin = -inv @ self._full[:, 3]
        direction = inv @ np.array([uv[0], uv[1], 1.0])  # its depth component is +1
        return origin, direction / np.linalg.norm(direction)

    # --- JSON -----------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """{"name", "width", "height", "projection": [12], "cam_from_lidar": [16]}, row-major."""
        return {"name": self.name, "width": self.width, "height": self.height,
                "projection": [float(x) for x in self.projection.ravel()],
                "cam_from_lidar": [float(x) for x in self.cam_from_lidar.ravel()]}

    @staticmethod
    def from_dict(d) -> Camera:
        """The inverse of ``to_dict``; InputError on a missing key or a bad value."""
        if not isinstance(d, dict):
            raise InputError(f"camera must be an object, got {type(d).__name__}")
        missing = [k for k in ("name", "width", "height", "projection", "cam_from_lidar")
                   if k not in d]
        if missing:
            raise InputError(f"camera lacks {', '.join(missing)}")
        return Camera(d["name"], d["projection"], d["cam_from_lidar"], d["width"], d["height"])


def kitti_camera(calib, width=None, height=None, name: str = "image_2") -> Camera:
    """KITTI camera 2 of a ``sane.scene.Calibration``: P2 over rect_from_velo; the size from the
    arguments, else the calibration's image_size."""
    w, h = calib.image_size
    return Camera(name, calib.P2, calib.rect_from_velo,
                  w if width is None else width, h if height is None else height)
