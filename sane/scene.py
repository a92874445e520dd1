"""The in-memory shape every reader yields and every consumer (benchmarks, platform) reads.

A dataset folder holds scenes; a scene holds frames in time order; a frame holds its points, its
pose, its reference labels and the camera images taken with it (none for LiDAR-only data).
Points are loaded lazily so a large folder can be walked cheaply; images stay files (only checked).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sane.camera import Camera

# KITTI object classes, the default ontology; DontCare is kept apart, never scored.
KITTI_CLASSES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc")
SCORED_CLASSES = ("Car", "Van", "Truck", "Pedestrian", "Cyclist")
VEHICLE_CLASSES = ("Car", "Van", "Truck", "Tram")
PEDESTRIAN_CLASSES = ("Pedestrian", "Person_sitting")
CYCLIST_CLASSES = ("Cyclist",)

KITTI_IMAGE_SIZE = (1242, 375)  # width, height of a KITTI camera-2 image


@dataclass
class Calibration:
    """Camera-2 calibration: rect_from_velo (4x4) = R_rect . Tr_velo_cam, and P2 (3x4)."""

    rect_from_velo: np.ndarray
    P2: np.ndarray
    image_size: tuple[int, int] = KITTI_IMAGE_SIZE
    extra: dict = field(default_factory=dict)  # other matrices as read (P0, Tr_imu_velo, ...)

    def project(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixel coordinates in image 2 and (N,) depth along the camera axis."""
        p = np.asarray(xyz, dtype=np.float64)[:, :3]
        cam = p @ self.rect_from_velo[:3, :3].T + self.rect_from_velo[:3, 3]
        img = cam @ self.P2[:, :3].T + self.P2[:, 3]
        depth = img[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = img[:, :2] / depth[:, None]
        return uv, depth

    def in_image(self, xyz: np.ndarray, min_depth: float = 0.1) -> np.ndarray:
        """(N,) mask of points in front of camera 2 that project inside its image."""
        uv, depth = self.project(xyz)
        w, h = self.image_size
        return (
            (depth > min_depth)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < w)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < h)
        )


@dataclass
class Labels:
    """Reference boxes of one frame, aligned arrays of length M."""

    boxes: np.ndarray  # (M, 7) float64
    classes: list[str]
    track_ids: np.ndarray  # (M,) int64, -1 where the data has no track
    attrs: dict[str, np.ndarray] = field(default_factory=dict)  # per-box extras, e.g. alpha, bbox2d
    dontcare: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (K, 4) image boxes

    @staticmethod
    def empty() -> Labels:
        return Labels(np.zeros((0, 7)), [], np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.boxes.shape[0])

    def select(self, mask) -> Labels:
        idx = np.flatnonzero(np.asarray(mask))
        return Labels(
            self.boxes[idx],
            [self.classes[i] for i in idx],
            self.track_ids[idx],
            {k: v[idx] for k, v in self.attrs.items()},
            self.dontcare,
        )


@dataclass
class FrameImage:
    """One camera's image of a frame: the camera model and the file, checked when read."""

    camera: Camera
    path: str  # absolute path of the PNG/JPEG file as read


@dataclass
class Frame:
    """One LiDAR sweep. ``points`` loads on first access and is then cached."""

    scene_id: str
    index: int  # position in the scene, 0-based
    frame_id: str  # the source's own name, e.g. "000007"
    load_points: Callable[[], np.ndarray]
    labels: Labels = field(default_factory=Labels.empty)
    pose: np.ndarray | None = None  # (4, 4) world_from_lidar
    timestamp: float | None = None  # seconds
    calib: Calibration | None = None
    source: str = ""  # path of the point file
    images: list[FrameImage] = field(default_factory=list)
    _points: np.ndarray | None = field(default=None, repr=False)

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = self.load_points()
        return self._points

    def drop_points(self) -> None:
        """Forget the cached points (walking a big folder keeps memory flat)."""
        self._points = None


@dataclass
class Scene:
    scene_id: str
    layout: str  # kitti-object | kitti-tracking | kitti-raw | json | synthetic
    frames: list[Frame]
    source: str = ""

    @property
    def has_poses(self) -> bool:
        return bool(self.frames) and all(f.pose is not None for f in self.frames)
