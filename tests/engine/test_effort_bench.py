"""``python -m sane.bench effort``: the offline driver and the benchmark's JSON on a synthetic street."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys

import pytest

from sane.bench import effort as bench
from sane.bench.__main__ import main
from sane.configurations import CONFIGURATIONS
from sane.effort.run import effort_records
from sane.errors import InputError
from sane.io import load_dataset, write_json_scene
from sane.synthetic import SyntheticConfig, make_scene

KEYS = {"actions_per_object", "seconds_per_object", "seconds_per_object_scaled", "looking_seconds_per_object",
        "mean_iou", "recall_50", "per_class"}


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    """Four frames of a seeded synthetic street (moving ego, moving and parked objects)."""
    folder = tmp_path_factory.mktemp("street")
    write_json_scene(folder / "scene.json", make_scene(SyntheticConfig(seed=0, n_frames=4)),
                     points_dir=folder / "points")
    return folder


@pytest.fixture(scope="module")
def result(street, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "effort.json"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["effort", "--data", str(street), "--json", str(out)]) == 0
    line = json.loads(printed.getvalue().strip().splitlines()[-1])  # one JSON object, the last line
    assert json.loads(out.read_text()) == line
    return line


def test_json_keys(result):
    assert {"objects", "target", "configurations", "speedup_actions", "failures", "goals"} <= set(result)
    assert result["target"] == 0.7 and result["objects"] > 20
    assert list(result["configurations"]) == list(CONFIGURATIONS)
    for conf in result["configurations"].values():
        assert KEYS <= set(conf)
        assert conf["objects"] == result["objects"]
        assert conf["reached"] >= 0.9  # the edits get nearly every object to the target
    for name, conf in result["configurations"].items():
        # every object costs at least its assist (a carry counts its share of the frame key in actions_per_object),
        # but for auto: a box an accepted track put on the frame costs nothing when it is right
        assert conf["policy_actions_per_object"] >= (0.0 if name == "auto" else 1.0)
        assert "Car" in conf["per_class"] and KEYS - {"per_class"} <= set(conf["per_class"]["Car"])
    base, full = result["configurations"]["baseline"], result["configurations"]["full"]
    # the paper's seconds beside the model's, scaled by the one time scale
    paper = result["paper"]
    assert set(paper) == set(CONFIGURATIONS) and paper["baseline"]["paper_seconds"] == 29.00
    assert paper["full"]["paper_seconds"] == 9.48 and "paper_seconds" not in paper["oneclick"]  # Table 1: two rows
    for name, conf in result["configurations"].items():
        assert 0 < conf["looking_seconds_per_object"] < conf["seconds_per_object"]
        assert conf["seconds_per_object_scaled"] == pytest.approx(conf["seconds_per_object"] * result["time_scale"],
                                                                  abs=0.02)
        assert paper[name]["model_ratio"] == pytest.approx(conf["seconds_per_object"] / base["seconds_per_object"],
                                                           abs=1e-3)
    assert result["speedup_actions"] == pytest.approx(base["actions_per_object"] / full["actions_per_object"], rel=1e-2)


def test_each_configuration_uses_only_its_assists(result):
    conf = result["configurations"]
    assert conf["baseline"]["assists"]["oneclick"] == conf["baseline"]["assists"]["proposal"] == 0
    assert conf["oneclick"]["assists"]["oneclick"] > 0 and conf["oneclick"]["assists"]["proposal"] == 0
    assert conf["full"]["assists"]["proposal"] > 0
    assert conf["baseline"]["assists"]["carry"] > 0  # later frames of a track are carried (by copy)
    assert "accept" not in conf["baseline"]["actions_by_kind"]
    assert conf["auto"]["assists"]["track"] > 0 and "track" not in conf["full"]["assists"]


def test_whole_tracks_save_work_over_full(result):
    """The auto tool: one accept per track instead of a touch per frame."""
    conf = result["configurations"]
    assert conf["auto"]["actions_per_object"] < conf["full"]["actions_per_object"]
    assert conf["auto"]["seconds_per_object"] < conf["full"]["seconds_per_object"]
    assert result["speedup_actions_auto"] == pytest.approx(
        conf["baseline"]["actions_per_object"] / conf["auto"]["actions_per_object"], rel=1e-2)
    assert {"auto_4x_fewer_actions", "auto_4x_fewer_seconds", "auto_iou_at_least_baseline"} <= set(result["goals"])


def test_tracking_assists_save_work_on_a_moving_street(result):
    """The ego drives 8 m/s: copied boxes need a drag each frame, tracked ones far less."""
    conf = result["configurations"]
    assert conf["guided"]["actions_per_object"] < conf["baseline"]["actions_per_object"]
    seconds = {name: c["seconds_per_object"] for name, c in conf.items()}
    assert seconds["guided"] < seconds["motion"] < seconds["baseline"]
    assert conf["full"]["seconds_per_object"] < conf["baseline"]["seconds_per_object"]
    carry = result["failures"]["guided"]["carry"]
    assert carry["ok"] > result["failures"]["baseline"]["carry"]["ok"]
    assert {"by_class", "by_range", "by_age", "by_gap"} <= set(carry)


def test_same_seed_same_records(street):
    a, _ = effort_records(load_dataset(street), ["baseline", "guided"], seed=3)
    b, _ = effort_records(load_dataset(street), ["baseline", "guided"], seed=3)
    c, _ = effort_records(load_dataset(street), ["baseline", "guided"], seed=4)
    assert a == b and a != c
    assert all(r["iou"] >= 0 and r["actions"] >= 1 for r in a)


def test_bad_options(street):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    with pytest.raises(InputError):
        bench.run(parser.parse_args(["--data", str(street), "--configurations", "teleport"]))
    with pytest.raises(InputError):
        bench.run(parser.parse_args(["--data", str(street), "--target", "1.5"]))


def test_the_offline_driver_loads_no_torch_until_proposals_are_made():
    code = "import sys, sane.effort.run, sane.bench.effort; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_kitti_tracking(kitti_tracking_dir):
    """On the real KITTI tracking sample the guided tracker saves actions over the motion model
    (carrying frame by frame: with keyframe interpolation the motion path needs about as few)."""
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = ["--data", str(kitti_tracking_dir), "--configurations", "baseline,motion,guided", "--no-interpolation"]
    out = bench.run(parser.parse_args(args))
    conf = out["configurations"]
    assert out["objects"] > 30
    assert conf["guided"]["actions_per_object"] < conf["motion"]["actions_per_object"]
    assert conf["guided"]["seconds_per_object"] < conf["baseline"]["seconds_per_object"]
