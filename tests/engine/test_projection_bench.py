"""The projection benchmark: its protocol on a synthetic frame, its CLI on the real KITTI objects."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.bench.__main__ import main
from sane.bench.projection import evaluate, frame_errors
from sane.camera import kitti_camera
from sane.scene import Calibration, Frame, Labels, Scene

P2 = np.array([[707.0, 0.0, 604.0, 45.0], [0.0, 707.0, 180.0, 0.0], [0.0, 0.0, 1.0, 0.005]])
RECT_FROM_VELO = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08],
                           [1.0, 0.0, 0.0, -0.27], [0.0, 0.0, 0.0, 1.0]])


def _frame(shift=(0.0, 0.0, 0.0, 0.0), occluded=(0, 0, 1), truncated=(0.0, 0.0, 0.0)):
    calib = Calibration(RECT_FROM_VELO, P2)
    boxes = np.array([[12.0, 2.0, -0.9, 4.0, 1.7, 1.5, 0.3],
                      [20.0, -3.0, -0.8, 0.8, 0.6, 1.8, 1.0],
                      [30.0, 1.0, -0.9, 4.2, 1.8, 1.5, 0.0]])
    bbox = kitti_camera(calib).box_rectangles(boxes) + np.asarray(shift)
    attrs = {"bbox2d": bbox, "occluded": np.array(occluded), "truncated": np.array(truncated)}
    labels = Labels(boxes, ["Car", "Pedestrian", "Car"], np.full(3, -1), attrs)
    return Frame("s", 0, "000000", lambda: np.zeros((0, 4), np.float32), labels=labels,
                 calib=calib)


def test_exact_2d_boxes_give_zero_error():
    classes, err, hidden = frame_errors(_frame())
    assert classes == ["Car", "Pedestrian"] and hidden == 0  # the occluded car is left out
    np.testing.assert_allclose(err, 0.0, atol=1e-9)


def test_error_is_the_largest_coordinate_difference():
    _, err, _ = frame_errors(_frame(shift=(1.0, -2.0, 0.5, 3.0)))
    np.testing.assert_allclose(err, 3.0)


def test_truncated_objects_are_left_out():
    classes, _, _ = frame_errors(_frame(truncated=(0.3, 0.005, 0.0), occluded=(0, 0, 0)))
    assert classes == ["Pedestrian", "Car"]


def test_frames_without_calib_or_2d_boxes_are_skipped():
    f = _frame()
    f.calib = None
    assert frame_errors(f)[1].size == 0
    g = _frame()
    del g.labels.attrs["bbox2d"]
    assert frame_errors(g)[1].size == 0


def test_evaluate_keys_and_per_class():
    out = evaluate([Scene("s", "synthetic", [_frame(shift=(0, 0, 2.0, 0))])])
    assert out["objects"] == 2 and out["frames"] == 1 and out["not_visible"] == 0
    assert out["median_px_error"] == pytest.approx(2.0)
    assert out["p90_px_error"] == pytest.approx(2.0)
    assert set(out["per_class"]) == {"Car", "Pedestrian"}
    assert out["per_class"]["Car"]["objects"] == 1


def test_cli_refuses_a_folder_without_2d_boxes(tmp_path, capsys):
    velo = tmp_path / "velodyne"
    velo.mkdir()
    np.zeros((10, 4), np.float32).tofile(velo / "000000.bin")
    assert main(["projection", "--data", str(tmp_path)]) == 2
    assert "2D box" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["object", "object_extra"])
def test_cli_on_real_kitti_objects(data_dir, name, tmp_path, capsys):
    folder = data_dir / "kitti" / name
    if not folder.is_dir():
        pytest.skip(f"{folder} not found")
    out_file = tmp_path / "projection.json"
    assert main(["projection", "--data", str(folder), "--json", str(out_file)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    result = json.loads(line)
    assert result == json.loads(out_file.read_text())
    assert {"objects", "median_px_error", "p90_px_error", "mean_px_error", "per_class",
            "data"} <= set(result)
    assert result["objects"] >= 10 and result["not_visible"] == 0
    # measured: median 0.40 px (object), 0.34 px (object_extra); cars p90 under 1 px
    assert result["median_px_error"] < 2.0
    assert result["per_class"]["Car"]["p90_px_error"] < 3.0
