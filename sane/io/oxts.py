"""KITTI OXTS GPS/IMU records -> poses, exactly as the KITTI devkit's ``convertOxtsToPose``.

Each record has 30 numbers: lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz
wf wl wu pos_accuracy vel_accuracy navstat numsats posmode velmode orimode. The devkit projects
lat/lon with a Mercator scale fixed by the FIRST record's latitude (``latToScale``,
``latlonToMercator``), builds R = Rz(yaw) Ry(pitch) Rx(roll), and expresses every IMU pose relative
to the first one, so the world frame is the first IMU pose. LiDAR poses follow from the calib's
``Tr_imu_velo`` (velo_from_imu): world_from_lidar = world_from_imu @ inv(velo_from_imu).
"""

from __future__ import annotations

import glob
import os

import numpy as np

from sane.errors import InputError
from sane.io.files import text_lines

OXTS_FIELDS = 30
EARTH_RADIUS = 6378137.0  # metres, as in the devkit


def read_oxts(path) -> np.ndarray:
    """A tracking ``oxts/SSSS.txt`` (one record per line) -> (N, 30) float64."""
    rows = []
    for lineno, line in text_lines(path):
        tok = line.split()
        if len(tok) != OXTS_FIELDS:
            raise InputError(f"line {lineno}: expected {OXTS_FIELDS} fields, got {len(tok)}", path)
        try:
            rows.append([float(t) for t in tok])
        except ValueError as exc:
            raise InputError(f"line {lineno}: {exc}", path) from None
    if not rows:
        raise InputError("oxts file holds no records", path)
    arr = np.array(rows, dtype=np.float64)
    if not np.isfinite(arr[:, :6]).all():
        raise InputError("oxts position/orientation holds NaN or inf", path)
    if np.any(np.abs(arr[:, 0]) >= 90.0) or np.any(np.abs(arr[:, 1]) > 360.0):
        raise InputError("oxts latitude / longitude out of range (degrees)", path)
    if np.any(np.abs(arr[:, 2]) > 1e5) or np.any(np.abs(arr[:, 3:6]) > 100.0):
        raise InputError("oxts altitude (m) / roll, pitch, yaw (rad) out of range", path)
    return arr


def read_raw_oxts(folder) -> tuple[np.ndarray, list[int]]:
    """A raw drive's ``oxts/data/*.txt`` (one record per file) -> (N, 30) and frame numbers."""
    files = sorted(glob.glob(os.path.join(os.fspath(folder), "*.txt")))
    if not files:
        raise InputError("no oxts records (*.txt)", folder)
    rows, frames = [], []
    for f in files:
        rows.append(read_oxts(f)[0])
        stem = os.path.basename(f)[:-4]
        if not stem.isdigit():
            raise InputError("oxts file name is not a frame number", f)
        frames.append(int(stem))
    return np.array(rows), frames


def lat_to_scale(lat: float) -> float:
    """The devkit's ``latToScale``: Mercator scale for a latitude in degrees."""
    return float(np.cos(lat * np.pi / 180.0))


def latlon_to_mercator(lat, lon, scale: float):
    """The devkit's ``latlonToMercator``: metres east (mx) and north (my)."""
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    mx = scale * lon * np.pi * EARTH_RADIUS / 180.0
    my = scale * EARTH_RADIUS * np.log(np.tan((90.0 + lat) * np.pi / 360.0))
    return mx, my


def oxts_to_imu_poses(oxts: np.ndarray) -> np.ndarray:
    """(N, 30) records -> (N, 4, 4) world_from_imu, the first record being the identity."""
    o = np.asarray(oxts, dtype=np.float64).reshape(-1, OXTS_FIELDS)
    scale = lat_to_scale(o[0, 0])
    mx, my = latlon_to_mercator(o[:, 0], o[:, 1], scale)
    rx, ry, rz = o[:, 3], o[:, 4], o[:, 5]
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    n = o.shape[0]
    one, zero = np.ones(n), np.zeros(n)
    Rx = np.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], 1).reshape(n, 3, 3)
    Ry = np.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], 1).reshape(n, 3, 3)
    Rz = np.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], 1).reshape(n, 3, 3)
    R = Rz @ Ry @ Rx
    t = np.stack([mx, my, o[:, 2]], 1)
    # inv(T0) @ T, with the rigid inverse written out: exact identity for the first record and
    # no cancellation error from the ~1e6 m Mercator coordinates
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R[0].T @ R
    T[:, :3, 3] = (t - t[0]) @ R[0]
    return T


def imu_to_lidar_poses(world_from_imu: np.ndarray, velo_from_imu: np.ndarray) -> np.ndarray:
    """world_from_lidar = world_from_imu @ inv(velo_from_imu), for (N, 4, 4) poses."""
    return np.asarray(world_from_imu) @ np.linalg.inv(np.asarray(velo_from_imu, dtype=np.float64))
