"""Sequences without ego poses (the aiMotive sample has none): tracking, carries, interpolation and a
track's front work in the sensor frame, never half in the world, and say which frame they used.

A synthetic street driven by a moving ego, its poses stripped, stands in for any such sequence;
the real aiMotive folder is used too when the shared data is there."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import points_in_boxes
from sane.errors import InputError
from sane.iou import bev_iou
from sane.synthetic import SyntheticConfig, make_scene
from sane.tracking import (
    SENSOR,
    WORLD,
    Observation,
    carry_to_end,
    interpolate_boxes,
    motion_frame,
    predict_tracks,
    track_front,
    track_next_frame,
)
from tests.conftest import IN_CI, shared_data_dir

VEHICLES = ("Car", "Van", "Truck")


def _strip(scene):
    for f in scene.frames:
        f.pose = None
    return scene


@pytest.fixture(scope="module")
def street():
    """A 5-frame synthetic street seen by an ego driving at 8 m/s (the tool tests' scene), with poses."""
    return make_scene(SyntheticConfig(seed=0, n_frames=5))


@pytest.fixture(scope="module")
def poseless_street():
    return _strip(make_scene(SyntheticConfig(seed=0, n_frames=5)))


@pytest.fixture(scope="module")
def aimotive():
    path = shared_data_dir() / "aimotive" / "highway_night"
    if not (path / "scene.json").is_file():
        if IN_CI:
            pytest.fail(f"the aiMotive sample is missing at {path} -- required under CI=true")
        pytest.skip(f"the aiMotive sample is not at {path} (set SANE_DATA_DIR)")
    from sane.io import load_dataset

    (scene,) = load_dataset(path)
    return scene


def _refs(scene, k) -> dict:
    labels = scene.frames[k].labels
    return {int(t): np.asarray(b, dtype=np.float64) for b, t in zip(labels.boxes, labels.track_ids)}


def _tracks(scene, start: int, steps: int, min_points: int = 20) -> list[int]:
    """Vehicle tracks with at least ``min_points`` points on frame ``start`` and a reference box on
    each of the ``steps`` frames after it."""
    labels, pts = scene.frames[start].labels, scene.frames[start].points[:, :3]
    out = []
    for box, cls, t in zip(labels.boxes, labels.classes, labels.track_ids):
        inside = int(points_in_boxes(pts, np.asarray(box)[None]).sum())
        if cls in VEHICLES and inside >= min_points and all(int(t) in _refs(scene, start + k)
                                                            for k in range(1, steps + 1)):
            out.append(int(t))
    return out


def _frames(scene, indices):
    return [{"points": scene.frames[k].points, "pose": scene.frames[k].pose, "time": scene.frames[k].timestamp}
            for k in indices]


def _carried_ious(scene, res, ids, start: int) -> np.ndarray:
    return np.array([bev_iou(res.boxes[s, j], _refs(scene, start + s + 1)[t])
                     for j, t in enumerate(ids) for s in range(int(res.carried[j]))])


def _pose(yaw, tx=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    p = np.eye(4)
    p[:2, :2] = [[c, -s], [s, c]]
    p[0, 3] = tx
    return p


# --- the rule ---------------------------------------------------------------------------------------

def test_the_world_only_when_every_pose_is_there():
    assert motion_frame([np.eye(4), _pose(0.3, 5.0)]) == WORLD
    assert motion_frame([np.eye(4), None]) == SENSOR  # one missing: the whole computation in the sensor frame
    assert motion_frame([None, None]) == SENSOR and motion_frame([]) == SENSOR
    with pytest.raises(InputError, match="4x4"):  # a broken pose is bad input, not a missing one
        motion_frame([np.eye(3)])
    with pytest.raises(InputError, match="4x4"):
        motion_frame([np.full((4, 4), np.nan)])


def test_a_track_front_with_some_poses_missing_is_judged_in_the_sensor_frame():
    """The track's boxes were seen from frames whose poses turn by 180 degrees; the new box's frame
    has none. Read as the identity, that missing pose would turn the new box against its own track
    in the sensor frame, where all of them face the same way."""
    box = np.array([10.0, 2.0, -0.8, 4.2, 1.8, 1.5, 0.0])
    track = np.stack([box, box + [2.0, 0, 0, 0, 0, 0, 0]])
    same, turned = track_front(box, track, [_pose(np.pi), _pose(np.pi)], None)
    assert not turned and same[6] == pytest.approx(0.0)
    same, turned = track_front(box, track, [_pose(np.pi), None], _pose(np.pi))
    assert not turned
    # with every pose there, the world frame decides (the frames did turn by 180 degrees)
    _, turned = track_front(box, track, [_pose(np.pi), _pose(np.pi)], _pose(0.0))
    assert turned


def test_the_motion_model_runs_in_the_sensor_frame_without_poses(street, poseless_street):
    """Two observations in the sensor frame give the object's velocity relative to the driving ego:
    a constant velocity there is still a model, and the prediction lands on the object."""
    ids = _tracks(street, 1, 1)
    assert ids
    for scene, frame in ((street, True), (poseless_street, False)):
        f0, f1, f2 = scene.frames[:3]
        hist = [[Observation(_refs(scene, 0)[t], f0.timestamp, f0.pose)] for t in ids]
        prev = np.array([_refs(scene, 1)[t] for t in ids])
        pred = predict_tracks(prev, hist, f1.pose, f2.pose, time_prev=f1.timestamp, time_next=f2.timestamp)
        assert bool(pred.world.all()) is frame and bool(pred.world.any()) is frame
        ious = [bev_iou(b, _refs(scene, 2)[t]) for b, t in zip(pred.boxes, ids)]
        assert min(ious) >= 0.5, np.round(ious, 3)
    # a history with one pose missing is no world track, whatever the frames beside it have
    f0, f1, f2 = street.frames[:3]
    hist = [[Observation(_refs(street, 0)[ids[0]], f0.timestamp, None)]]
    pred = predict_tracks(_refs(street, 1)[ids[0]][None], hist, f1.pose, f2.pose)
    assert not pred.world[0]


# --- carries and interpolation on a synthetic street without poses -----------------------------------

def test_a_carry_without_poses_runs_in_the_sensor_frame_and_lands_on_the_objects(street, poseless_street):
    ids = _tracks(poseless_street, 0, 4)
    assert len(ids) >= 5
    start = np.array([_refs(poseless_street, 0)[t] for t in ids])
    res = carry_to_end(start, _frames(poseless_street, range(1, 5)), method="guided")
    assert res.frame == SENSOR
    ious = _carried_ious(poseless_street, res, ids, 0)
    assert ious.size >= 3 * len(ids)  # most tracks went on to the end
    assert np.mean(ious >= 0.5) >= 0.9 and ious.mean() >= 0.8, np.round(ious, 3)
    # the same street with its poses: the world frame, and the answer says so
    posed = carry_to_end(start, _frames(street, range(1, 5)), pose_start=street.frames[0].pose, method="guided")
    assert posed.frame == WORLD
    # one frame without a pose (or the start, or a history) and the carry is in the sensor frame
    frames = _frames(street, range(1, 5))
    frames[2]["pose"] = None
    assert carry_to_end(start, frames, pose_start=street.frames[0].pose, method="motion").frame == SENSOR
    assert carry_to_end(start, _frames(street, range(1, 5)), method="motion").frame == SENSOR
    hist = [[Observation(b, None, None)] for b in start]
    assert carry_to_end(start, _frames(street, range(1, 3)), history=hist, pose_start=street.frames[0].pose,
                        method="motion").frame == SENSOR


def test_interpolation_without_poses_runs_in_the_sensor_frame(street, poseless_street):
    ids = _tracks(poseless_street, 0, 4)
    a = np.array([_refs(poseless_street, 0)[t] for t in ids])
    b = np.array([_refs(poseless_street, 4)[t] for t in ids])
    res = interpolate_boxes(a, b, None, [f.timestamp for f in poseless_street.frames],
                            [poseless_street.frames[k].points for k in (1, 2, 3)])
    assert res.frame == SENSOR
    ious = np.array([bev_iou(res.boxes[k, j], _refs(poseless_street, k)[t]) for j, t in enumerate(ids)
                     for k in (1, 2, 3)])
    assert np.mean(ious >= 0.5) >= 0.9, np.round(ious, 3)
    poses = [f.pose for f in street.frames]
    assert interpolate_boxes(a, b, poses, None, None).frame == WORLD
    assert interpolate_boxes(a, b, [*poses[:2], None, *poses[3:]], None, None).frame == SENSOR


# --- the real sequence without poses ---------------------------------------------------------------

def test_the_aimotive_sequence_is_carried_and_interpolated_in_the_sensor_frame(aimotive):
    assert not aimotive.has_poses
    for start_k in (0, 20):
        ids = _tracks(aimotive, start_k, 8)
        assert len(ids) >= 3
        start = np.array([_refs(aimotive, start_k)[t] for t in ids])
        res = carry_to_end(start, _frames(aimotive, range(start_k + 1, start_k + 9)), method="guided")
        assert res.frame == SENSOR
        ious = _carried_ious(aimotive, res, ids, start_k)
        assert ious.size >= 8 * (len(ids) - 1)  # every track but a far one goes on through the 8 frames
        assert np.mean(ious >= 0.5) >= 0.9 and ious.mean() >= 0.8, np.round(ious, 3)
        b = np.array([_refs(aimotive, start_k + 4)[t] for t in ids])
        interp = interpolate_boxes(start, b, None, None, [aimotive.frames[start_k + k].points for k in (1, 2, 3)])
        assert interp.frame == SENSOR
        ious = np.array([bev_iou(interp.boxes[k, j], _refs(aimotive, start_k + k)[t]) for j, t in enumerate(ids)
                         for k in (1, 2, 3)])
        assert np.mean(ious >= 0.5) >= 0.9, np.round(ious, 3)


def test_one_step_on_the_aimotive_sequence_without_history(aimotive):
    """A worker's first → on the sequence: no history, no poses; the guided step lands on the cars."""
    ids = _tracks(aimotive, 10, 1)
    prev = np.array([_refs(aimotive, 10)[t] for t in ids])
    out = track_next_frame(prev, None, aimotive.frames[11].points, None, None)
    ious = np.array([bev_iou(b, _refs(aimotive, 11)[t]) for b, t in zip(out, ids)])
    assert np.mean(ious >= 0.5) >= 0.9, np.round(ious, 3)


def test_the_tracking_bench_says_which_frame_it_tracked_in(tmp_path):
    import argparse

    from sane.bench import tracking as bench
    from sane.io import write_json_scene
    from sane.synthetic import scene_with_objects

    scene = scene_with_objects([{"cls": "Car", "box": [12, -3, 0, 4.2, 1.8, 1.5, 0], "velocity": (6.0, 0.0)}],
                               n_frames=3, ego_speed=4.0, horizontal_resolution=0.4)
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    for frame in (WORLD, SENSOR):
        if frame == SENSOR:
            _strip(scene)
        folder = tmp_path / frame
        write_json_scene(folder / "scene.json", scene, points_dir=folder / "points")
        result = bench.run(parser.parse_args(["--data", str(folder), "--steps", "1", "--methods", "motion"]))
        assert result["frame"] == frame and result["pairs"] == 2
