"""Read limits (points per frame, bytes per point file) checked before a file is read whole, and JSON
scenes confined to their own folder."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from sane.errors import InputError
from sane.io import ReadLimits, load_dataset, read_json, read_points, write_points
from sane.io.limits import DEFAULT_MAX_FILE_BYTES, DEFAULT_MAX_POINTS

CONFINED = ReadLimits(json_inside_folder=True)
BIG = 300 * 1024 * 1024  # 19,660,800 KITTI points


def _sparse(path, size=BIG):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.truncate(size)  # sparse: no disk cost
    return path


def _write(path, points):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_points(path, points)


def _pts(n=100, seed=0):
    return np.random.default_rng(seed).random((n, 4)).astype(np.float32)


def test_defaults():
    assert DEFAULT_MAX_POINTS == 2_000_000 and DEFAULT_MAX_FILE_BYTES == 200 * 1024 * 1024
    assert ReadLimits() == ReadLimits(2_000_000, 200 * 1024 * 1024, False)
    for bad in (0, -1, 1.5, True, "10"):
        with pytest.raises(InputError, match="positive integer"):
            ReadLimits(max_points=bad)


def test_sparse_300mb_bin_is_refused_fast(tmp_path):
    path = _sparse(tmp_path / "zero.bin")
    start = time.perf_counter()
    with pytest.raises(InputError) as exc:
        read_points(path)
    assert time.perf_counter() - start < 1.0
    assert exc.value.path == str(path)
    assert exc.value.reason == ("has 19,660,800 points, more than the limit of 2,000,000 "
                                "(SANE_MAX_POINTS_PER_FRAME)")


def test_sparse_bin_in_a_folder_is_refused_on_load(tmp_path):
    _sparse(tmp_path / "velodyne" / "000000.bin")
    scene = load_dataset(tmp_path)[0]  # points load lazily
    with pytest.raises(InputError, match="19,660,800 points"):
        scene.frames[0].load_points()


def test_bytes_limit(tmp_path):
    write_points(tmp_path / "a.bin", _pts(100))  # 1,600 bytes
    with pytest.raises(InputError, match=r"point file has 1,600 bytes, more than the limit of 1,000 "
                                         r"\(SANE_MAX_POINT_FILE_BYTES\)"):
        read_points(tmp_path / "a.bin", limits=ReadLimits(max_file_bytes=1000))
    assert read_points(tmp_path / "a.bin", limits=ReadLimits(max_file_bytes=1600)).shape == (100, 4)


@pytest.mark.parametrize("name", ["a.bin", "a.pcd.bin", "a.npy", "a.pcd"])
def test_points_limit_every_format(tmp_path, name):
    write_points(tmp_path / name, _pts(100))
    assert read_points(tmp_path / name, limits=ReadLimits(max_points=100)).shape == (100, 4)
    with pytest.raises(InputError, match="has 100 points, more than the limit of 99 "):
        read_points(tmp_path / name, limits=ReadLimits(max_points=99))


def test_npy_shape_counts_before_reading(tmp_path):
    path = tmp_path / "big.npy"
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": (19_660_800, 4)})
        f.truncate(f.tell() + BIG)
    start = time.perf_counter()
    with pytest.raises(InputError, match="has 19,660,800 points, more than the limit of 2,000,000"):
        read_points(path)
    assert time.perf_counter() - start < 1.0


def test_pcd_header_counts_before_reading(tmp_path):
    path = tmp_path / "big.pcd"
    path.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                     b"WIDTH 3000000\nHEIGHT 1\nPOINTS 3000000\nDATA ascii\n1 2 3\n")
    with pytest.raises(InputError, match="has 3,000,000 points, more than the limit of 2,000,000"):
        read_points(path)


def test_pcd_file_bytes_before_reading(tmp_path):
    path = tmp_path / "padded.pcd"
    with open(path, "wb") as f:
        f.write(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n")
        f.truncate(BIG)
    with pytest.raises(InputError, match=r"point file has 314,572,800 bytes, more than the limit of "
                                         r"209,715,200 \(SANE_MAX_POINT_FILE_BYTES\)"):
        read_points(path)


# --- JSON scenes stay in their folder -----------------------------------------------------------


def _scene_file(folder, *entries):
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"format": "sane-scene", "version": 1, "scene_id": "s",
           "frames": [{"frame_id": str(k), "points": e} for k, e in enumerate(entries)]}
    path = folder / "scene.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("entry, reason", [
    ("/etc/passwd", "is an absolute path"),
    ("../x.bin", "climbs out with '..'"),
    ("sub/../../x.bin", "climbs out with '..'"),
])
def test_json_entries_outside_are_refused(tmp_path, entry, reason):
    write_points(tmp_path / "x.bin", _pts())
    path = _scene_file(tmp_path / "scene", entry)
    with pytest.raises(InputError) as exc:
        read_json(path, CONFINED)
    assert exc.value.path == str(path)
    assert f"frame 0: 'points' entry {entry!r} {reason}" in exc.value.reason
    assert "only files inside its own folder" in exc.value.reason
    with pytest.raises(InputError, match=reason):
        load_dataset(path.parent, CONFINED)


def test_json_symlink_leaving_the_folder_is_refused(tmp_path):
    write_points(tmp_path / "x.bin", _pts())
    folder = tmp_path / "scene"
    folder.mkdir()
    os.symlink(tmp_path / "x.bin", folder / "link.bin")
    os.symlink(tmp_path, folder / "up")
    path = _scene_file(folder, "link.bin")
    with pytest.raises(InputError, match="'link.bin' resolves outside the scene's folder"):
        read_json(path, CONFINED)
    path = _scene_file(folder, "up/x.bin")
    with pytest.raises(InputError, match="'up/x.bin' resolves outside the scene's folder"):
        read_json(path, CONFINED)


def test_json_symlink_swapped_after_the_scan_is_refused(tmp_path):
    write_points(tmp_path / "x.bin", _pts())
    folder = tmp_path / "scene"
    _write(folder / "a.bin", _pts())
    scene = read_json(_scene_file(folder, "a.bin"), CONFINED)
    os.unlink(folder / "a.bin")
    os.symlink(tmp_path / "x.bin", folder / "a.bin")
    with pytest.raises(InputError, match="resolves outside"):
        scene.frames[0].load_points()


def test_json_files_inside_still_read(tmp_path):
    folder = tmp_path / "scene"
    _write(folder / "a.bin", _pts(10, 1))
    _write(folder / "deep" / "er" / "b.npy", _pts(20, 2))
    _write(folder / "store" / "c.pcd", _pts(30, 3))
    os.symlink(folder / "store" / "c.pcd", folder / "link.pcd")  # a link staying inside
    os.symlink(folder / "deep", folder / "alias")
    path = _scene_file(folder, "a.bin", "deep/er/b.npy", "./link.pcd", "alias/er/b.npy")
    scene = read_json(path, CONFINED)
    assert [len(f.points) for f in scene.frames] == [10, 20, 30, 20]


def test_json_limits_apply_to_named_files(tmp_path):
    folder = tmp_path / "scene"
    _write(folder / "a.bin", _pts(100))
    scene = load_dataset(_scene_file(folder, "a.bin"), ReadLimits(max_points=50))[0]
    with pytest.raises(InputError, match="has 100 points, more than the limit of 50"):
        scene.frames[0].load_points()


def test_nuscenes_lidar_file_is_confined(tmp_path):
    folder = tmp_path / "nu"
    folder.mkdir()
    (folder / "boxes.json").write_text(json.dumps({"lidar_file": "/etc/passwd", "objects": []}))
    with pytest.raises(InputError, match="'lidar_file' entry '/etc/passwd' is an absolute path"):
        read_json(folder / "boxes.json", CONFINED)
