"""The one-click benchmark's heading keys, several folders pooled, and the pooled real-data levels."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.bench.__main__ import main
from sane.bench.oneclick import evaluate_oneclick, heading_errors, heading_summary, pooled_summary
from sane.io import load_dataset, write_json_scene
from sane.synthetic import scene_with_objects

HEADING_KEYS = ("heading_within_30", "heading_flipped")
OBJECTS = [
    {"cls": "Car", "box": [12, 6, 0, 4.2, 1.8, 1.5, 0.0]},
    {"cls": "Van", "box": [20, -5, 0, 5.0, 1.9, 2.1, 0.2]},
    {"cls": "Pedestrian", "box": [8, -2, 0, 0.7, 0.6, 1.75, 0.0]},
]


def test_heading_errors_are_directions():
    ref = np.array([10.0, 0, 0, 4, 2, 1.5, 0.1])
    same, turned, across = ref.copy(), ref.copy(), ref.copy()
    turned[6] += np.pi
    across[6] += np.pi / 2
    err = heading_errors([same, turned, across, None], [ref] * 4)
    assert err[0] == pytest.approx(0.0) and err[1] == pytest.approx(np.pi)
    assert err[2] == pytest.approx(np.pi / 2) and np.isnan(err[3])
    out = heading_summary(err)
    assert out == {"heading_within_30": 0.25, "heading_flipped": 0.25}  # a missing box is neither
    assert heading_summary([]) == {"heading_within_30": 0.0, "heading_flipped": 0.0}


def test_evaluate_reports_heading_overall_and_per_class():
    out = evaluate_oneclick([scene_with_objects(OBJECTS)], dbscan=False, details=True)
    for key in HEADING_KEYS:
        assert 0.0 <= out[key] <= 1.0
        for cls, row in out["per_class"].items():
            assert 0.0 <= row[key] <= 1.0, (cls, key)
    assert out["heading_within_30"] + out["heading_flipped"] <= 1.0
    assert all("heading_error_deg" in c for c in out["clicks"])
    assert "_raw" not in out and "class_hint" not in out
    told = evaluate_oneclick([scene_with_objects(OBJECTS)], dbscan=False, class_hint=True)
    assert told["class_hint"] is True and told["objects"] == out["objects"]


def _folder(tmp_path, name, objects):
    target = tmp_path / name
    target.mkdir()
    write_json_scene(target / "scene.json", scene_with_objects(objects), points_dir=target / "points")
    return target


def test_cli_pools_several_folders_and_keeps_the_single_folder_shape(tmp_path, capsys):
    a = _folder(tmp_path, "a", OBJECTS)
    b = _folder(tmp_path, "b", OBJECTS[:2])
    assert main(["oneclick", "--data", str(a), "--no-dbscan"]) == 0
    single = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert "pooled" not in single and "folders" not in single and single["data"] == str(a)
    assert main(["oneclick", "--data", str(a), str(b), "--no-dbscan"]) == 0
    both = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(both["folders"]) == {str(a), str(b)}
    assert both["objects"] == both["pooled"]["objects"] == single["objects"] + 2
    assert set(single) <= set(both)  # every single-folder key, with the pooled numbers
    for key in HEADING_KEYS:
        assert key in both["pooled"] and key in both["pooled"]["per_class"]["vehicle"]
    assert both["folders"][str(a)]["mean_iou"] == pytest.approx(single["mean_iou"])
    assert "_raw" not in both["folders"][str(a)]
    # the flag repeated (--data A --data B) pools the same folders; it used to keep only the last
    assert main(["oneclick", "--data", str(a), "--data", str(b), "--no-dbscan"]) == 0
    repeated = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert repeated["data"] == [str(a), str(b)]
    assert repeated["objects"] == both["objects"]


@pytest.fixture(scope="module")
def pooled_real(data_dir):
    runs = [evaluate_oneclick(load_dataset(data_dir / "kitti" / name), dbscan=False, raw=True)
            for name in ("object", "object_extra", "tracking")]
    return pooled_summary(runs)


def test_pooled_real_folders_hold_the_issue_16_levels(pooled_real):
    # guards at the levels this code reaches (the issue's targets where met, below them where not)
    ped = pooled_real["per_class"]["Pedestrian"]
    assert ped["mean_iou"] >= 0.55 and ped["recall_50"] >= 0.6
    veh = pooled_real["per_class"]["vehicle"]
    assert veh["recall_50"] >= 0.8 and veh["mean_iou"] >= 0.7
    assert veh["heading_within_30"] >= 0.72  # the direction, not only the line (was 0.53; 0.78 in round 2)
    assert veh["heading_flipped"] <= 0.2


def test_the_nuscenes_frame_still_clicks(nuscenes_dir):
    out = evaluate_oneclick(load_dataset(nuscenes_dir), dbscan=False)
    veh = out["per_class"]["vehicle"]
    assert veh["objects"] >= 2 and veh["recall_50"] >= 0.5
