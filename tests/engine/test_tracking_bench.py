"""The tracking benchmark: protocol, keys, short sequences, and the targets on real KITTI data."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from sane.bench import tracking as bench
from sane.io import write_json_scene
from sane.synthetic import scene_with_objects


def _args(data, **kw):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    argv = ["--data", str(data)]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def short_json_scene(tmp_path_factory):
    """Three synthetic frames written as a sane-scene JSON folder (shorter than 5 + 1 frames)."""
    scene = scene_with_objects(
        [{"cls": "Car", "box": [12, -3, 0, 4.2, 1.8, 1.5, 0], "velocity": (6.0, 0.0)},
         {"cls": "Car", "box": [20, 3.5, 0, 4.4, 1.9, 1.6, np.pi], "velocity": (-5.0, 0.0)},
         {"cls": "Pedestrian", "box": [9, 6, 0, 0.8, 0.7, 1.75, 1.5], "velocity": (0.0, 1.2)}],
        n_frames=3, ego_speed=4.0, horizontal_resolution=0.4,
    )
    folder = tmp_path_factory.mktemp("short")
    write_json_scene(folder / "scene.json", scene, points_dir=folder / "points")
    return folder


def test_short_sequence_keys_and_skipped_chains(short_json_scene):
    result = bench.run(_args(short_json_scene, steps=5))
    assert result["pairs"] == 6  # 3 tracks x 2 steps
    assert set(result["methods"]) == {"copy", "motion", "guided"}
    for scores in result["methods"].values():
        assert {"iou_1", "recall_1", "iou_5", "recall_5"} <= set(scores)
        assert scores["iou_5"] == 0.0 and scores["recall_5"] == 0.0  # no chain reaches 5
    assert result["chains_K"] == 0
    assert result["horizons"]["guided"]["2"]["n"] == 3  # chains are scored as far as they go
    assert result["guided_ms_per_box"] > 0
    guided = result["methods"]["guided"]
    assert guided["recall_1"] == 1.0 and guided["iou_1"] > 0.8


def test_steps_option_names_the_keys(short_json_scene):
    result = bench.run(_args(short_json_scene, steps=2, methods="motion,guided"))
    assert set(result["methods"]) == {"motion", "guided"}
    assert "iou_2" in result["methods"]["guided"] and result["chains_K"] == 3


def test_bad_options(short_json_scene):
    from sane.errors import InputError

    with pytest.raises(InputError):
        bench.run(_args(short_json_scene, steps=0))
    with pytest.raises(InputError):
        bench.run(_args(short_json_scene, methods="teleport"))


def test_kitti_tracking_targets(kitti_tracking_dir):
    """On the real KITTI tracking sample, guided beats the motion model on iou_1 and recall_5."""
    result = bench.run(_args(kitti_tracking_dir, steps=5))
    assert result["pairs"] > 30
    motion, guided = result["methods"]["motion"], result["methods"]["guided"]
    assert guided["iou_1"] > motion["iou_1"]
    assert guided["recall_5"] > motion["recall_5"]
    assert result["methods"]["copy"]["iou_1"] < guided["iou_1"]


def test_oneclick_start_keys(short_json_scene):
    result = bench.run(_args(short_json_scene, steps=2, start="oneclick", methods="motion,guided"))
    assert result["start"] == "oneclick"
    assert result["oneclick_tried"] == 6 and 0 < result["oneclick_started"] <= 6  # 3 tracks x 2 starts
    assert result["pairs"] == 6 and set(result["horizons"]["guided"]) == {"1", "2"}
    ref = bench.run(_args(short_json_scene, steps=2, methods="guided"))
    assert ref["start"] == "reference" and "oneclick_started" not in ref
    with pytest.raises(SystemExit):
        _args(short_json_scene, start="magic")


def test_ten_step_horizons(short_json_scene):
    result = bench.run(_args(short_json_scene, steps=10, methods="guided"))
    assert set(result["horizons"]["guided"]) == {str(h) for h in range(1, 11)}
    assert {"iou_10", "recall_10"} <= set(result["methods"]["guided"])


def test_kitti_tracking_ten_step_targets(kitti_tracking_dir):
    """The issue's bars on 10-step chains: guided from the reference IoU >= 0.85 and recall >= 0.95
    at step 10, from the one-click start recall >= 0.85; guided beats motion at every horizon."""
    ref = bench.run(_args(kitti_tracking_dir, steps=10, methods="motion,guided"))
    g = ref["methods"]["guided"]
    assert ref["chains_K"] > 0
    assert g["iou_10"] >= 0.85 and g["recall_10"] >= 0.95
    for start in (ref, bench.run(_args(kitti_tracking_dir, steps=10, start="oneclick", methods="motion,guided"))):
        for h, v in start["horizons"]["guided"].items():
            assert v["iou"] > start["horizons"]["motion"][h]["iou"], (start["start"], h)
        if start["start"] == "oneclick":
            assert start["methods"]["guided"]["recall_10"] >= 0.85


def test_command_line_prints_and_writes_json(short_json_scene, tmp_path):
    import json
    import os
    import subprocess
    import sys

    out = tmp_path / "tracking.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "sane.bench", "tracking", "--data", str(short_json_scene),
         "--steps", "2", "--json", str(out)],
        capture_output=True, text=True, env=env, timeout=120, check=True,
    )
    last = json.loads(proc.stdout.strip().splitlines()[-1])
    assert last == json.loads(out.read_text())
    assert {"pairs", "methods", "guided_ms_per_box"} <= set(last)
    assert set(last["methods"]["guided"]) >= {"iou_1", "recall_1", "iou_2", "recall_2"}
