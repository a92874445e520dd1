"""Keyframe interpolation in the effort benchmark: keyframes, one K per pair, the fills checked."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

import sane.effort.keyframes as keyframes
from sane.bench import effort as bench
from sane.effort.keyframes import (
    DEFAULT_KEYFRAME_EVERY,
    MIN_TRACK_FRAMES,
    interpolation_method,
    is_keyframe,
    keyframe_before,
)
from sane.effort.run import effort_records
from sane.synthetic import SyntheticConfig, make_scene


def _summary(records, frame_changes, every):
    return bench.summarize(records, frame_changes, 0.7, "skilled", every)


@pytest.fixture(scope="module")
def straight():
    """Ten frames of a quiet street: the ego drives straight, cars drive or park, no people."""
    return make_scene(SyntheticConfig(seed=1, n_frames=10, n_cars=8, n_vans=1, n_trucks=0, n_pedestrians=0,
                                      n_cyclists=0))


@pytest.fixture(scope="module")
def runs(straight):
    """motion and guided with the default keyframes and with the frame-by-frame carry, same scene and seeds."""
    out = {}
    for every in (DEFAULT_KEYFRAME_EVERY, None):
        recs, fc = effort_records([straight], ["motion", "guided"], keyframe_every=every)
        out[every] = (recs, _summary(recs, fc, every)["configurations"])
        for f in straight.frames:
            f.drop_points()
    return out


def test_keyframe_schedule():
    """First frame, every k-th after it, the last frame; the keyframe before any other frame."""
    assert [k for k in range(12) if is_keyframe(k, 0, 11, 5)] == [0, 5, 10, 11]
    assert [k for k in range(3, 9) if is_keyframe(k, 3, 8, 5)] == [3, 8]
    assert [keyframe_before(k, 0, 5) for k in (1, 4, 5, 6, 10, 11)] == [0, 0, 0, 5, 5, 10]
    assert [k for k in range(4) if is_keyframe(k, 0, 3, 1)] == [0, 1, 2, 3]


def test_which_configurations_interpolate():
    """The tool's K comes with the motion feature and uses the strongest tracker."""
    assert interpolation_method(("draw",)) is None
    assert interpolation_method(("draw", "oneclick")) is None
    assert interpolation_method(("draw", "motion")) == "motion"
    assert interpolation_method(("draw", "motion", "guided")) == "guided"
    assert interpolation_method(("draw", "oneclick", "motion", "guided", "proposals")) == "guided"


def test_a_long_straight_track_needs_fewer_edits_with_interpolation(runs):
    """Ten frames of steady traffic: the fills save the motion model's per-frame edits (the K and
    Shift+K presses they cost are another matter: whether they pay depends on how well the person
    reads the object, sane.effort.perception), and the fills end at least as good as the carry."""
    (keyed, with_k), (_, carry) = runs[DEFAULT_KEYFRAME_EVERY], runs[None]
    for name in ("motion", "guided"):
        w, c = with_k[name], carry[name]
        assert w["objects"] == c["objects"] > 30
        assert w["assists"]["interpolate"] > 0 and "interpolate" not in c["assists"]
        assert w["actions_by_kind"]["interpolate"] > 0 and "interpolate" not in c["actions_by_kind"]
        assert w["mean_iou"] >= c["mean_iou"]
    assert with_k["motion"]["actions_by_kind"]["drag"] < carry["motion"]["actions_by_kind"]["drag"]
    fills = [r for r in keyed if r["assist"] == "interpolate"]
    assert np.mean([r["iou"] for r in fills]) > 0.7  # the engine's fills are good boxes on their own
    assert all(r["gap"] >= 2 for r in fills)


@pytest.mark.parametrize("every", [3, DEFAULT_KEYFRAME_EVERY])
def test_one_k_per_keyframe_pair_and_fills_between(straight, every):
    recs, _ = effort_records([straight], ["guided"], keyframe_every=every)
    for f in straight.frames:
        f.drop_points()
    by_track: dict = {}
    for r in recs:
        by_track.setdefault(r["track"], []).append(r)
    checked = 0
    for rs in by_track.values():
        frames = sorted(int(r["frame"]) for r in rs)
        if frames != list(range(frames[0], frames[-1] + 1)):
            continue  # a track that left the protocol somewhere: several segments
        first, last = frames[0], frames[-1]
        k = every if last - first + 1 >= MIN_TRACK_FRAMES else 1
        keys = [f for f in frames if is_keyframe(f - first, 0, last - first, k)]
        pairs = sum(1 for a, b in zip(keys, keys[1:]) if b - a >= 2)
        assert sum(r["kinds"].get("interpolate", 0) for r in rs) == pairs
        filled = sorted(int(r["frame"]) for r in rs if r["assist"] == "interpolate")
        assert filled == [f for f in frames if f not in keys]
        assert sum(r["kinds"].get("confirm", 0) for r in rs) <= 1  # Shift+K once per segment at most
        checked += pairs > 0
    assert checked >= 3


def test_fills_come_from_the_engine_as_the_platform_asks(straight, monkeypatch):
    """Every K is one interpolate_boxes call for one track: the poses and times of frames a..b, the
    points of the frames between, refined (guided) or the path alone (motion)."""
    calls = []
    real = keyframes.interpolate_boxes

    def spy(box_a, box_b, poses, times, points, params=None, **kw):
        calls.append((np.shape(box_a), len(times), None if points is None else len(points), kw))
        return real(box_a, box_b, poses, times, points, params, **kw)

    monkeypatch.setattr(keyframes, "interpolate_boxes", spy)
    recs, _ = effort_records([straight], ["guided", "motion"], keyframe_every=5)
    presses = {c: sum(r["kinds"].get("interpolate", 0) for r in recs if r["config"] == c) for c in ("guided", "motion")}
    assert len(calls) == presses["guided"] + presses["motion"] > 0
    for shape, n_times, n_points, kw in calls:
        assert shape == (1, 7)
        assert n_points is None or n_points == n_times - 2
        assert kw["refine"] == (n_points is not None)
        assert (kw["keyframe_points"] is not None) == kw["refine"]
    assert sum(kw["refine"] for *_, kw in calls) == presses["guided"]


def test_one_frame_tracks_are_not_interpolated():
    """A one-frame scene has nothing to fill: the records are the same with or without interpolation."""
    scene = make_scene(SyntheticConfig(seed=2, n_frames=1))
    a, fa = effort_records([scene], ["guided", "full"], keyframe_every=5)
    b, fb = effort_records([scene], ["guided", "full"], keyframe_every=None)
    assert a == b and fa == fb
    assert all(r["assist"] != "interpolate" and "interpolate" not in r["kinds"] for r in a)


def test_short_tracks_are_carried_not_interpolated():
    """Below MIN_TRACK_FRAMES the segment is carried frame by frame: the same records as without."""
    scene = make_scene(SyntheticConfig(seed=3, n_frames=MIN_TRACK_FRAMES - 1, n_pedestrians=0, n_cyclists=0))
    a, _ = effort_records([scene], ["guided"])
    b, _ = effort_records([scene], ["guided"], keyframe_every=None)
    assert [r["tool_actions"] for r in a] == pytest.approx([r["tool_actions"] for r in b])
    assert all(r["assist"] != "interpolate" for r in a)


def test_a_two_frame_track_is_carried_not_interpolated():
    scene = make_scene(SyntheticConfig(seed=3, n_frames=2, n_pedestrians=0, n_cyclists=0))
    recs, _ = effort_records([scene], ["guided"], keyframe_every=5)
    assert recs and all(r["assist"] != "interpolate" and "interpolate" not in r["kinds"] for r in recs)
    assert any(r["assist"] == "carry" for r in recs)


def test_options(straight, tmp_path):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--data", "x"])
    assert args.keyframe_every == DEFAULT_KEYFRAME_EVERY and not args.interpolation  # off by default
    assert parser.parse_args(["--data", "x", "--interpolation"]).interpolation
    with pytest.raises(Exception):  # noqa: B017 - InputError before any data is read
        bench.run(parser.parse_args(["--data", str(tmp_path), "--interpolation", "--keyframe-every", "0"]))


def test_kitti_tracking_with_and_without_interpolation(kitti_tracking_dir):
    """On the real KITTI tracking sample the fills are used and are good boxes; without the option
    nothing is interpolated (today's figures)."""
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    base = ["--data", str(kitti_tracking_dir), "--configurations", "motion,guided"]
    with_k = bench.run(parser.parse_args([*base, "--interpolation"]))
    without = bench.run(parser.parse_args(base))
    for name in ("motion", "guided"):
        w, o = with_k["configurations"][name], without["configurations"][name]
        assert w["objects"] == o["objects"] > 30
        assert w["assists"]["interpolate"] > 0 and "interpolate" not in o["assists"]
        assert w["recall_50"] >= 0.9
    assert with_k["interpolation"]["methods"] == {"motion": "motion", "guided": "guided"}
    assert without["interpolation"]["keyframe_every"] is None
