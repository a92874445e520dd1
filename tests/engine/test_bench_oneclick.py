"""``python -m sane.bench oneclick``: the protocol's keys on synthetic and real folders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.bench.__main__ import main
from sane.bench.oneclick import evaluate_oneclick
from sane.oneclick import OneClickParams
from sane.segmentation.geometric import GeometricSegmenter
from sane.synthetic import scene_with_objects

KEYS = ("objects", "mean_iou", "std_iou", "recall_50", "recall_70", "latency_ms_p50",
        "latency_ms_p95", "context_ms_p50", "dbscan_latency_ms_p50", "speedup_vs_dbscan",
        "segmenter", "per_class")
CLASS_KEYS = ("objects", "mean_iou", "recall_50", "recall_70")

OBJECTS = [
    {"cls": "Car", "box": [12, 3, 0, 4.0, 1.8, 1.5, 0]},
    {"cls": "Car", "box": [16.5, 3, 0, 4.0, 1.8, 1.5, 0]},
    {"cls": "Van", "box": [20, -4, 0, 5.0, 1.9, 2.1, 0.2]},
    {"cls": "Pedestrian", "box": [8, -2, 0, 0.7, 0.6, 1.75, 0.0]},
    {"cls": "Cyclist", "box": [10, 6, 0, 1.8, 0.6, 1.7, 1.4]},
    {"cls": "Misc", "box": [25, 8, 0, 1.0, 1.0, 1.0, 0.0]},  # not a scored class
]


@pytest.fixture(scope="module")
def scene():
    return scene_with_objects(OBJECTS)


def _check_keys(out: dict) -> None:
    for key in KEYS:
        assert key in out, key
    for cls, row in out["per_class"].items():
        for key in CLASS_KEYS:
            assert key in row, (cls, key)
    assert 0.0 <= out["recall_70"] <= out["recall_50"] <= 1.0
    assert out["latency_ms_p50"] <= out["latency_ms_p95"]


def test_evaluate_on_synthetic_scene(scene):
    out = evaluate_oneclick([scene], "geometric", None, min_points=20)
    _check_keys(out)
    assert out["objects"] == 5  # Misc is never scored
    assert set(out["per_class"]) == {"Car", "Van", "Pedestrian", "Cyclist", "vehicle"}
    assert out["per_class"]["vehicle"]["objects"] == 3
    assert out["segmenter"] == "geometric" and out["frames"] == 1
    assert out["recall_50"] >= 0.8 and out["mean_iou"] > 0.6
    assert out["dbscan_latency_ms_p50"] > 0 and out["speedup_vs_dbscan"] > 0
    assert out["speedup_vs_dbscan"] == pytest.approx(out["dbscan_latency_ms_p50"] / out["latency_ms_p50"])


def test_evaluate_takes_a_segmenter_object_and_params(scene):
    out = evaluate_oneclick([scene], GeometricSegmenter(), OneClickParams(mode="dbscan"),
                            min_points=20, dbscan=False, details=True)
    _check_keys(out)
    assert out["mode"] == "dbscan" and out["dbscan_latency_ms_p50"] == 0.0
    assert len(out["clicks"]) == out["objects"]
    assert {c["class"] for c in out["clicks"]} == {"Car", "Van", "Pedestrian", "Cyclist"}
    # a higher point threshold scores fewer objects
    few = evaluate_oneclick([scene], "geometric", None, min_points=400, dbscan=False)
    assert few["objects"] < out["objects"]


def test_cli_on_a_json_scene_folder(scene, tmp_path, capsys):
    from sane.io import write_json_scene

    write_json_scene(tmp_path / "scene.json", scene, points_dir=tmp_path / "points")
    target = tmp_path / "out.json"
    assert main(["oneclick", "--data", str(tmp_path), "--json", str(target)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    printed = json.loads(line)
    _check_keys(printed)
    assert json.loads(target.read_text()) == printed
    assert printed["objects"] == 5


def test_cli_refuses_a_missing_folder(tmp_path, capsys):
    assert main(["oneclick", "--data", str(tmp_path / "nowhere")]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_on_real_kitti_objects(kitti_object_dir, capsys):
    assert main(["oneclick", "--data", str(kitti_object_dir), "--no-dbscan"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    _check_keys(out)
    assert out["objects"] > 10 and "vehicle" in out["per_class"]
    assert out["per_class"]["vehicle"]["recall_50"] > 0.5


def test_the_ceiling_and_the_breakdown_tell_clustering_from_fitting(scene):
    """The ceiling is the fit on each reference box's own points: a perfect cluster. Its figures sit
    beside one-click's in every class, and the breakdown splits the objects by range and side."""
    out = evaluate_oneclick([scene], "geometric", None, min_points=20, dbscan=False, details=True)
    for cls, row in out["per_class"].items():
        assert 0.0 <= row["ceiling_recall_50"] <= 1.0 and 0.0 <= row["ceiling_mean_iou"] <= 1.0, cls
    assert out["per_class"]["vehicle"]["ceiling_recall_50"] == 1.0  # clean synthetic cars: the fit is good
    for click in out["clicks"]:
        assert 0.0 <= click["cluster_recall"] <= 1.0 and 0.0 <= click["cluster_precision"] <= 1.0
        if click["iou"] > 0:
            assert click["cluster_recall"] > 0.5  # the click's cluster holds most of its object
    veh = out["breakdown"]["vehicle"]
    assert sum(b["objects"] for b in veh["range"].values()) == out["per_class"]["vehicle"]["objects"]
    assert set(veh["range"]) <= {"0-20", "20-40", "40-60", "60-80", "80+"}
    assert sum(s["objects"] for s in veh["side"].values()) == 3 and set(veh["side"]) == {"ahead"}
    assert set(out["breakdown"]) == {"vehicle", "Pedestrian", "Cyclist"}


def test_the_ceiling_fails_where_the_reference_box_holds_nothing(scene):
    from sane.bench.oneclick import ceiling_fit
    from sane.oneclick import build_context

    frame = scene.frames[0]
    ctx = build_context(frame.points, "geometric")
    empty = [200.0, 200.0, 0.0, 4.0, 1.8, 1.5, 0.0]  # far outside the frame
    iou, own = ceiling_fit(ctx, np.array(empty), OneClickParams())
    assert iou == 0.0 and own.size == 0
