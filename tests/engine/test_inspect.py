"""``python -m sane.inspect DIR`` on every real folder, and its refusal of bad folders."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sane.inspect import inspect, main

KEYS = {"layout", "scenes", "frames", "points", "boxes_by_class", "dontcare", "points_in_box"}


def test_inspect_kitti_object(kitti_object_dir):
    for path in (kitti_object_dir, kitti_object_dir / "training"):
        s = inspect(path)
        assert KEYS <= set(s)
        assert s["layout"] == "kitti-object" and s["scenes"] == 1 and s["frames"] == 10
        assert s["boxes_by_class"] == {"Car": 21, "Cyclist": 2, "Misc": 1, "Pedestrian": 2,
                                       "Truck": 1}
        assert s["dontcare"] == 25
        pts = s["points"]
        assert 110_000 <= pts["min"] <= pts["median"] <= pts["max"] < 130_000
        assert s["points_in_box"]["min"] >= 1


def test_inspect_kitti_tracking(kitti_tracking_dir):
    s = inspect(kitti_tracking_dir)
    assert s["layout"] == "kitti-tracking" and s["scenes"] == 2 and s["frames"] == 17
    assert s["boxes_by_class"] == {"Car": 6, "Cyclist": 12, "Pedestrian": 6, "Van": 19}
    assert s["points_in_box"]["min"] >= 1 and s["has_poses"]
    assert s == inspect(kitti_tracking_dir / "training") | {"path": str(kitti_tracking_dir)}


def test_inspect_nuscenes(nuscenes_dir):
    s = inspect(nuscenes_dir)
    assert s["layout"] == "json" and s["frames"] == 1 and s["dontcare"] == 0
    assert sum(s["boxes_by_class"].values()) == 69
    assert s["points"] == {"min": 34688, "median": 34688.0, "max": 34688}
    assert s["empty_boxes"] == 3  # exactly the boxes with num_lidar_pts == 0


def test_main_prints_one_json_line(kitti_object_dir, capsys):
    assert main([str(kitti_object_dir)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and json.loads(out[0])["frames"] == 10


def test_main_bad_folder(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and str(tmp_path) in captured.err
    assert main([str(tmp_path / "missing")]) == 2


def test_module_entry_point(tmp_path, nuscenes_dir):
    ok = subprocess.run([sys.executable, "-m", "sane.inspect", str(nuscenes_dir)],
                        capture_output=True, text=True, check=False)
    assert ok.returncode == 0 and json.loads(ok.stdout)["layout"] == "json"
    bad = subprocess.run([sys.executable, "-m", "sane.inspect", str(tmp_path)],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "no supported data layout" in bad.stderr


def test_corrupt_point_file_exits_2(tmp_path, capsys):
    (tmp_path / "velodyne").mkdir()
    (tmp_path / "velodyne" / "000000.bin").write_bytes(b"\x00" * 15)
    assert main([str(tmp_path)]) == 2
    assert "000000.bin" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [[], ["a", "b"]])
def test_main_usage(argv):
    with pytest.raises(SystemExit) as err:
        main(argv)
    assert err.value.code == 2
