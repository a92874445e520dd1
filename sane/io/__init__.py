"""Data readers and writers: point clouds, KITTI files, JSON scenes, and folder layout detection.

Everything yields the shared shapes of ``sane.scene`` and refuses bad input with
``sane.errors.InputError`` naming the file.
"""

from sane.io.json_scene import read_json, read_json_scene, read_nuscenes_boxes, write_json_scene
from sane.io.kitti import (
    read_kitti_calib,
    read_kitti_object_labels,
    read_kitti_raw_calib,
    read_kitti_tracking_labels,
    velo_from_imu,
    write_kitti_object_labels,
    write_kitti_tracking_labels,
)
from sane.io.layouts import LAYOUTS, detect_layout, load_dataset
from sane.io.limits import ReadLimits
from sane.io.oxts import imu_to_lidar_poses, oxts_to_imu_poses, read_oxts
from sane.io.pointcloud import read_points, write_pcd, write_points
from sane.io.tracklets import read_tracklets

__all__ = [
    "LAYOUTS", "ReadLimits", "detect_layout", "imu_to_lidar_poses", "load_dataset", "oxts_to_imu_poses",
    "read_json", "read_json_scene", "read_kitti_calib", "read_kitti_object_labels",
    "read_kitti_raw_calib", "read_kitti_tracking_labels", "read_nuscenes_boxes", "read_oxts",
    "read_points", "read_tracklets", "velo_from_imu", "write_json_scene",
    "write_kitti_object_labels", "write_kitti_tracking_labels", "write_pcd", "write_points",
]
