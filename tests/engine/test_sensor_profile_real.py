"""The sensor profile of every real folder: what is known of each scanner, measured from its points.

Known: KITTI's Velodyne HDL-64E (64 beams, +2.0 to -24.9 deg, 1.73 m above the road), nuScenes'
HDL-32E (32 beams, +10.67 to -30.67 deg, 1.84 m), aiMotive's Hesai Pandar64 (64 beams, +15 to -25
deg, dense 1/6 deg rings in the middle and a few widely spaced ones at the top and bottom, about
1.7 m above the road, LAS intensity 0..254 / 255). Tolerances as measured: KITTI's lower block sits
about 9 cm off the origin and its bottom ring meets the road only 4 m away, so seen from the origin
it reads about 1.3 deg high (-23.6 deg); KITTI's drives sit 1.74-1.81 m above their roads.
"""

from __future__ import annotations

import pytest

from sane.io import load_dataset
from sane.sensor import measure_profile, pick_frames

FOLDERS = ["kitti/object", "kitti/object_extra", "kitti/tracking", "nuscenes", "aimotive/highway_night"]
_profiles: dict = {}


def _profile(data_dir, name):
    if name not in _profiles:
        frames = [f for scene in load_dataset(data_dir / name) for f in scene.frames]
        _profiles[name] = measure_profile([frames[i].points for i in pick_frames(len(frames))])
    return _profiles[name]


@pytest.mark.parametrize("name", FOLDERS)
def test_every_real_scanner_turns_full_circle_on_a_unit_intensity_scale(data_dir, name):
    p = _profile(data_dir, name)
    assert p.full_turn and p.azimuth_coverage_deg == 360.0
    assert p.intensity_scale == "0..1"  # the readers put every source on 0..1
    assert not p.merged and p.ring_pattern != "irregular"
    assert p.range_max <= 250.0 and p.range_p50 < p.range_p95 < p.range_max
    assert p.points_per_frame > 30_000


@pytest.mark.parametrize("name", ["kitti/object", "kitti/object_extra", "kitti/tracking"])
def test_kitti_hdl64e(data_dir, name):
    p = _profile(data_dir, name)
    assert p.beams == 64
    assert p.elevation_top_deg == pytest.approx(2.0, abs=0.3)
    assert p.elevation_bottom_deg == pytest.approx(-24.9, abs=1.5)
    assert p.mounting_height == pytest.approx(1.73, abs=0.1)
    assert 0.35 <= p.ring_spacing_deg <= 0.45  # two blocks, 1/3 and 1/2 deg apart
    assert p.ring_pattern == "blocks"
    assert p.intensity_step == pytest.approx(0.01, abs=1e-4)  # KITTI's reflectance, two decimals
    assert 70.0 <= p.range_max <= 81.0  # the HDL-64E's returns end at 80 m in these frames


def test_nuscenes_hdl32e(data_dir):
    p = _profile(data_dir, "nuscenes")
    assert p.beams == 32
    assert p.elevation_top_deg == pytest.approx(10.67, abs=0.3)
    assert p.elevation_bottom_deg == pytest.approx(-30.67, abs=0.3)
    assert p.ring_spacing_deg == pytest.approx(1.33, abs=0.05)
    assert p.ring_pattern == "uniform"
    assert p.mounting_height == pytest.approx(1.84, abs=0.05)
    assert p.intensity_step == pytest.approx(1 / 255, rel=1e-3)  # 0..255 in the file, read as / 255


def test_aimotive_pandar64(data_dir):
    p = _profile(data_dir, "aimotive/highway_night")
    assert p.beams == 64
    assert p.elevation_top_deg == pytest.approx(15.0, abs=0.6)
    assert p.elevation_bottom_deg == pytest.approx(-25.0, abs=0.6)
    assert p.ring_spacing_deg == pytest.approx(1 / 6, abs=0.02)  # the dense middle
    assert p.ring_pattern == "blocks" and p.ring_step_max_deg > 20 * p.ring_step_min_deg  # non-uniform
    assert p.mounting_height == pytest.approx(1.7, abs=0.08)
    assert p.intensity_max == pytest.approx(254 / 255, abs=1e-4)
    assert p.intensity_step == pytest.approx(1 / 255, rel=1e-3)
    assert p.range_max > 150.0  # a highway: returns beyond KITTI's 80 m
