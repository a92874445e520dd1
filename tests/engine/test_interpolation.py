"""Keyframe interpolation: the motion path in the world frame, the guided refinement, the
interpolated mark, one size per track, and the interpolation benchmark (synthetic and real)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from sane.bench import interpolation as bench
from sane.boxes import transform_boxes, wrap_yaw
from sane.errors import InputError
from sane.io import write_json_scene
from sane.iou import bev_iou
from sane.synthetic import scene_with_objects
from sane.tracking.interpolate import interpolate_boxes, interpolate_path


@pytest.fixture(scope="module")
def turning_scene():
    # two cars seen from an ego that drives and turns: a fill in the sensor frame would bend
    return scene_with_objects(
        [{"cls": "Car", "box": [15, -3.5, 0, 4.4, 1.8, 1.5, 0], "velocity": (8.0, 0.0)},
         {"cls": "Car", "box": [22, 4.0, 0, 4.6, 1.9, 1.6, np.pi], "velocity": (-6.0, 0.0)}],
        n_frames=9, ego_speed=6.0, ego_yaw_rate=0.3,
    )


def _refs(scene, k):
    return scene.frames[k].labels.boxes


def _fill(scene, a, b, **kw):
    frames = scene.frames[a:b + 1]
    return interpolate_boxes(_refs(scene, a), _refs(scene, b), [f.pose for f in frames],
                             [f.timestamp for f in frames], [f.points for f in frames[1:-1]], **kw)


def test_the_path_is_straight_in_the_world_not_in_the_sensor_frame(turning_scene):
    sc = turning_scene
    frames = sc.frames[0:9]
    path, std = interpolate_path(_refs(sc, 0), _refs(sc, 8), [f.pose for f in frames],
                                 [f.timestamp for f in frames])
    assert path.shape == (9, 2, 7) and std.shape == (9, 2)
    for k in range(1, 8):  # objects move straight at constant speed: the path is exact
        for j in range(2):
            assert bev_iou(path[k, j], _refs(sc, k)[j]) > 0.95
    assert std[4, 0] > std[1, 0] > std[0, 0]  # least sure midway
    # without poses the same fill bends with the ego's turn and misses
    bent, _ = interpolate_path(_refs(sc, 0), _refs(sc, 8), None, [f.timestamp for f in frames])
    assert min(bev_iou(bent[4, j], _refs(sc, 4)[j]) for j in range(2)) < 0.8


def test_filled_frames_are_refined_and_marked(turning_scene):
    sc = turning_scene
    res = _fill(sc, 0, 8)
    assert res.boxes.shape == (9, 2, 7)
    assert res.interpolated[1:-1].all() and not res.interpolated[[0, -1]].any()
    assert np.array_equal(res.boxes[0], _refs(sc, 0)) and np.array_equal(res.boxes[-1], _refs(sc, 8))
    ious = [bev_iou(res.boxes[k, j], _refs(sc, k)[j]) for k in range(1, 8) for j in range(2)]
    assert min(ious) > 0.85, np.round(ious, 3)
    assert np.all(res.counts[1:-1] > 10) and np.all(res.counts[[0, -1]] == -1)


def test_the_search_recovers_a_path_the_motion_model_gets_wrong(turning_scene):
    """A keyframe box a little off its car: the straight path misses, the guided search puts each
    filled box back on its points."""
    sc = turning_scene
    # keyframe a drawn 0.6 m behind its car: the straight path between is wrong near a, and only
    # the search can fix it
    frames = sc.frames[2:9]
    a = _refs(sc, 2).copy()
    a[0, :2] -= [0.6, 0.0]
    res = interpolate_boxes(a, _refs(sc, 8), [f.pose for f in frames], [f.timestamp for f in frames],
                            [f.points for f in frames[1:-1]])
    path_only = interpolate_boxes(a, _refs(sc, 8), [f.pose for f in frames], [f.timestamp for f in frames],
                                  [f.points for f in frames[1:-1]], refine=False)
    guided = np.mean([bev_iou(res.boxes[k, 0], _refs(sc, 2 + k)[0]) for k in range(1, 3)])
    plain = np.mean([bev_iou(path_only.boxes[k, 0], _refs(sc, 2 + k)[0]) for k in range(1, 3)])
    assert guided > plain + 0.03, (guided, plain)


def test_one_size_for_the_whole_track(turning_scene):
    """Keyframe b drawn too short: the fill takes the size of the best-seen keyframe."""
    sc = turning_scene
    b = _refs(sc, 8).copy()
    b[:, 3] -= 0.8
    b[:, 2] -= 0.1
    frames = sc.frames[0:9]
    far = sc.frames[8].points[:1000]  # keyframe b "saw" far fewer points
    res = interpolate_boxes(_refs(sc, 0), b, [f.pose for f in frames], [f.timestamp for f in frames],
                            [f.points for f in frames[1:-1]],
                            keyframe_points=(sc.frames[0].points, far))
    assert np.allclose(res.sizes, _refs(sc, 0)[:, 3:6])
    assert np.allclose(res.boxes[1:-1, :, 3:6], _refs(sc, 0)[None, :, 3:6])
    given = interpolate_boxes(_refs(sc, 0), b, [f.pose for f in frames], [f.timestamp for f in frames],
                              None, sizes=np.array([[4.0, 1.7, 1.4], [4.0, 1.7, 1.4]]))
    assert np.allclose(given.boxes[1:-1, :, 3:6], [4.0, 1.7, 1.4])
    assert np.array_equal(given.boxes[-1], b)  # keyframes stay as the worker left them


def test_a_flipped_keyframe_is_the_same_box():
    a = np.array([[10.0, 0, 0, 4, 2, 1.5, 0.1]])
    b = np.array([[14.0, 0, 0, 4, 2, 1.5, wrap_yaw(0.3 + np.pi)]])
    path, _ = interpolate_path(a, b, None, [0.0, 0.1, 0.2, 0.3, 0.4])
    assert np.allclose(path[2, 0, :2], [12.0, 0.0])
    assert abs(wrap_yaw(path[2, 0, 6] - 0.2)) < 1e-9  # turned between, in a's convention


def test_interpolation_checks_its_input():
    a = np.zeros((1, 7)) + [10, 0, 0, 4, 2, 1.5, 0]
    with pytest.raises(InputError):
        interpolate_path(a, np.vstack([a, a]), None, [0.0, 0.1, 0.2])
    with pytest.raises(InputError):
        interpolate_path(a, a, None, [0.0, 0.1, 0.1])
    with pytest.raises(InputError):
        interpolate_path(a, a, [np.eye(4)] * 2, [0.0, 0.1, 0.2])
    with pytest.raises(InputError):
        interpolate_boxes(a, a, None, [0.0, 0.1, 0.2], [np.zeros((5, 4))] * 2)


def test_world_frame_round_trip(turning_scene):
    """The keyframes' world boxes are where the path starts and ends."""
    sc = turning_scene
    frames = sc.frames[0:5]
    path, _ = interpolate_path(_refs(sc, 0), _refs(sc, 4), [f.pose for f in frames],
                               [f.timestamp for f in frames])
    w = transform_boxes(path[4], frames[4].pose)
    assert np.allclose(w[:, :2], transform_boxes(_refs(sc, 4), frames[4].pose)[:, :2])


# --- the benchmark --------------------------------------------------------------------------------


def _args(data, **kw):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    argv = ["--data", str(data)]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def json_scene(tmp_path_factory, turning_scene):
    folder = tmp_path_factory.mktemp("interp")
    write_json_scene(folder / "scene.json", turning_scene, points_dir=folder / "points")
    return folder


def test_bench_keys_and_spacings(json_scene):
    result = bench.run(_args(json_scene, every="2,4"))
    assert result["every"] == [2, 4]
    assert set(result["k"]) == {"2", "4"}
    for k, n_between in (("2", 4 * 1), ("4", 2 * 3)):  # pairs x frames between
        r = result["k"][k]
        assert {"n", "mean_iou", "recall_50", "recall_70", "path_mean_iou", "path_recall_50"} <= set(r)
        assert r["n"] == 2 * n_between  # two cars
        assert r["mean_iou"] > 0.8 and r["recall_50"] == 1.0
    assert result["ms_per_box"] > 0
    with pytest.raises(InputError):
        bench.run(_args(json_scene, every="1"))
    with pytest.raises(InputError):
        bench.run(_args(json_scene, every="x"))


def test_bench_is_registered():
    from sane.bench.__main__ import BENCHMARKS

    assert BENCHMARKS["interpolation"] == "sane.bench.interpolation"


def test_kitti_tracking_interpolation_target(kitti_tracking_dir):
    """The issue's bar: keyframes every 5 frames, filled frames mean IoU >= 0.85."""
    result = bench.run(_args(kitti_tracking_dir, every="2,5,10"))
    assert result["k"]["5"]["n"] > 10
    assert result["k"]["5"]["mean_iou"] >= 0.85
    for k in ("2", "5", "10"):
        assert result["k"][k]["recall_50"] >= 0.95
