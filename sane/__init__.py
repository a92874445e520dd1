"""SAnE engine: pure numpy/scipy (torch only in sane.segmentation); never imports Django.

Conventions (see docs/architecture.md, "Conventions"): points are float32 (N, 4) x, y, z,
intensity in the LiDAR frame; boxes are float64 (M, 7) [x, y, z, l, w, h, yaw] with (x, y, z)
the geometric centre and yaw in [-pi, pi); poses are float64 (4, 4) world_from_lidar.
"""

__version__ = "0.1.0"
