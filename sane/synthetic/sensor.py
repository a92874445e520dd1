"""The simulated sensor: a spinning LiDAR (by default 64 beams like KITTI's HDL-64E; any beam count
and vertical field of view on request), and a KITTI-like camera 2.

The ray grid is (beam, azimuth column); beams are sorted from the top down and columns by sensor
azimuth, so the rays that can see one object form a rectangle of the grid (a slice of beams times
a run of columns), which is what makes per-object culling cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.scene import KITTI_IMAGE_SIZE, Calibration

# HDL-64E: an upper block of 32 lasers at ~1/3 degree spacing and a lower block at ~1/2 degree.
ELEVATIONS_DEG = np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.83, -24.8, 32)])
HDL64E = (64, 2.0, -24.8)  # (beams, top, bottom deg): the default scanner


def beam_elevations(beams: int = 64, top_deg: float = 2.0, bottom_deg: float = -24.8) -> np.ndarray:
    """Elevations (deg, descending) of the scanner's beams: the HDL-64E's two blocks for its own
    (beams, top, bottom), else ``beams`` spread evenly from ``top_deg`` to ``bottom_deg`` (as a
    32-beam HDL-32E or a 128-beam Ouster lays them out)."""
    if (int(beams), float(top_deg), float(bottom_deg)) == HDL64E:
        return ELEVATIONS_DEG.copy()
    return np.linspace(float(top_deg), float(bottom_deg), int(beams))


@dataclass(frozen=True)
class RayGrid:
    """Unit ray directions in the LiDAR frame, shape (n_beams, n_cols, 3)."""

    elevation: np.ndarray  # (n_beams,) radians, descending
    azimuth: np.ndarray  # (n_cols,) radians in [-pi, pi), ascending, column centres
    dirs: np.ndarray  # (n_beams, n_cols, 3) float64

    @property
    def step(self) -> float:
        return 2.0 * np.pi / self.azimuth.size

    def columns(self, lo: float, hi: float) -> np.ndarray:
        """Column indices whose azimuth lies in [lo, hi] (radians, sensor frame, may wrap)."""
        n = self.azimuth.size
        c0 = int(np.floor((lo + np.pi) / self.step - 0.5))
        c1 = int(np.ceil((hi + np.pi) / self.step - 0.5))
        if c1 - c0 + 1 >= n:
            return np.arange(n)
        return np.arange(c0, c1 + 1) % n

    def beams(self, lo: float, hi: float) -> slice:
        """The slice of beams whose elevation lies in [lo, hi] radians."""
        # elevation descends with the beam index
        b0 = int(np.searchsorted(-self.elevation, -hi, side="left"))
        b1 = int(np.searchsorted(-self.elevation, -lo, side="right"))
        return slice(b0, b1)


def ray_grid(horizontal_resolution_deg: float, elevations_deg=None) -> RayGrid:
    """The ray grid at the given horizontal resolution (rounded to whole columns) of beams at
    ``elevations_deg`` (descending; default the HDL-64E's)."""
    n_cols = max(8, int(round(360.0 / horizontal_resolution_deg)))
    az = -np.pi + (np.arange(n_cols) + 0.5) * (2.0 * np.pi / n_cols)
    el = np.radians(ELEVATIONS_DEG if elevations_deg is None else np.asarray(elevations_deg, dtype=np.float64))
    ce = np.cos(el)[:, None]
    dirs = np.empty((el.size, n_cols, 3))
    dirs[..., 0] = ce * np.cos(az)[None, :]
    dirs[..., 1] = ce * np.sin(az)[None, :]
    dirs[..., 2] = np.sin(el)[:, None]
    return RayGrid(el, az, dirs)


def kitti_like_calibration() -> Calibration:
    """Camera 2 looking forward as in KITTI: camera x = -lidar y, y = -lidar z, z = lidar x.

    Intrinsics and offsets are typical of KITTI's 2011_09_26 rig (rounded); the rotation is exact,
    so synthetic boxes convert to KITTI camera labels and back without tilt.
    """
    rect_from_velo = np.array(
        [
            [0.0, -1.0, 0.0, -0.004],
            [0.0, 0.0, -1.0, -0.076],
            [1.0, 0.0, 0.0, -0.272],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    f, cx, cy = 721.5, 609.6, 172.9
    P2 = np.array(
        [
            [f, 0.0, cx, 44.86],
            [0.0, f, cy, 0.2164],
            [0.0, 0.0, 1.0, 0.002746],
        ]
    )
    return Calibration(rect_from_velo=rect_from_velo, P2=P2, image_size=KITTI_IMAGE_SIZE)
