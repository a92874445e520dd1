"""The offboard pipeline: detections linked into tracks and each track refined from all its frames."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

import sane.autolabel.refine as refine_mod
from sane.autolabel import autolabel_scene, refine_track
from sane.autolabel.detect import Detections
from sane.autolabel.refine import keep_near_faces, smooth_positions
from sane.bench import autolabel as bench
from sane.bench.__main__ import main
from sane.boxes import wrap_yaw
from sane.errors import InputError
from sane.io import write_json_scene
from sane.synthetic import scene_with_objects


def pose_at(x: float, y: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    p = np.eye(4)
    p[:2, :2] = [[c, -s], [s, c]]
    p[:2, 3] = (x, y)
    return p


def test_one_size_keeps_the_faces_the_scanner_saw():
    """A car ahead, seen from behind: the longer size moves its front, not its rear."""
    box = np.array([[10.0, 0.0, -0.8, 3.6, 1.6, 1.4, 0.0]])
    out = keep_near_faces(box, np.array([4.4, 1.8, 1.6]))[0]
    assert out[0] - out[3] / 2 == pytest.approx(10.0 - 1.8)  # the rear face stays
    assert out[1] == pytest.approx(0.0)  # seen end-on: the sensor is inside the width slab, both sides move
    assert out[2] - out[5] / 2 == pytest.approx(-0.8 - 0.7)  # the bottom stays on the ground
    side = np.array([[0.0, 8.0, -0.8, 3.6, 1.6, 1.4, 0.0]])  # beside the sensor: its near side stays
    out = keep_near_faces(side, np.array([4.4, 1.8, 1.6]))[0]
    assert out[1] - out[4] / 2 == pytest.approx(8.0 - 0.8) and out[0] == pytest.approx(0.0)


def test_smoothing_takes_the_jitter_out_of_a_straight_drive():
    rng = np.random.default_rng(0)
    t = np.arange(20) * 0.1
    truth = np.column_stack([5.0 + 10.0 * t, 2.0 + 0.0 * t, np.zeros_like(t)])
    noisy = truth + np.column_stack([rng.normal(0, 0.15, (20, 2)), np.zeros(20)])
    pos, vel = smooth_positions(t, noisy, np.ones(20))
    assert np.abs(pos - truth)[:, :2].mean() < 0.6 * np.abs(noisy - truth)[:, :2].mean()
    assert np.median(vel[:, 0]) == pytest.approx(10.0, abs=1.0)


def test_a_turning_car_gets_its_heading_from_its_motion_in_the_world():
    """A car on a quarter circle seen by a moving ego: each frame's detection heading is flipped,
    but its world motion says where it drives."""
    n, r = 20, 15.0
    t = np.arange(n) * 0.1
    ang = np.linspace(0, np.pi / 2, n)
    world = np.column_stack([r * np.sin(ang), r - r * np.cos(ang)])
    true_yaw = ang
    poses = [pose_at(2.0 * k * 0.1, 0.0) for k in range(n)]  # the ego drives 2 m/s along x
    boxes = np.array([[world[k, 0] - poses[k][0, 3], world[k, 1], -0.8, 4.0, 1.7, 1.5, wrap_yaw(true_yaw[k] + np.pi)]
                      for k in range(n)])
    ref = refine_track(boxes, np.full(n, 0.9), ["Car"] * n, poses=poses, times=t)
    assert ref.moving and ref.frame == "world"
    err = np.abs(wrap_yaw(ref.boxes[:, 6] - true_yaw))
    assert np.median(err) < np.deg2rad(10)


def test_a_parked_car_gets_one_heading_and_its_front_from_most_detections():
    n = 8
    yaws = np.full(n, 0.3)
    yaws[[1, 4]] += np.pi  # two detections face backwards
    yaws += np.random.default_rng(1).normal(0, 0.05, n)
    boxes = np.column_stack([np.full(n, 12.0), np.full(n, 4.0), np.full(n, -0.8), np.full(n, 4.0), np.full(n, 1.7),
                             np.full(n, 1.5), wrap_yaw(yaws)])
    ref = refine_track(boxes, np.full(n, 0.8), ["Car"] * n, poses=[np.eye(4)] * n)
    assert not ref.moving
    assert np.allclose(ref.boxes[:, 6], ref.boxes[0, 6]) and abs(wrap_yaw(ref.boxes[0, 6] - 0.3)) < 0.05


def test_class_vote_size_and_confidence():
    n = 6
    boxes = np.tile([20.0, 0.0, -0.8, 4.0, 1.7, 1.5, 0.0], (n, 1))
    boxes[:, 3] = [3.0, 4.2, 4.3, 4.1, 3.2, 3.1]
    counts = np.array([50, 400, 420, 390, 60, 40])
    ref = refine_track(boxes, [0.9, 0.8, 0.9, 0.7, 0.2, 0.3], ["Car", "Van", "Car", "Car", "Van", "Van"],
                       counts=counts)
    assert ref.class_name == "Car"  # 2.5 of score against 1.3
    assert np.allclose(ref.boxes[:, 3], 4.2)  # the best-seen frames' length, for every frame
    one = refine_track(boxes[:1], [0.9], ["Car"])
    assert 0 < one.confidence < ref.confidence  # one detection is weaker evidence than six
    with pytest.raises(InputError):
        refine_track(boxes, [0.9], ["Car"] * n)
    with pytest.raises(InputError):
        refine_track(np.zeros((0, 7)), [], [])


def _det(boxes, scores, cls="Car"):
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    return Detections(b, [cls] * len(b), np.asarray(scores, dtype=np.float64), np.full(len(b), 100))


def test_linking_births_deaths_and_an_occlusion_gap():
    """Car A drives through all ten frames but is missed on frames 4 and 5 (a gap the linker fills);
    car B is born on frame 3 and gone after frame 6; a one-frame clutter detection stays its own."""
    n = 10
    dets = []
    for k in range(n):
        boxes, scores = [], []
        if k not in (4, 5):
            boxes.append([5.0 + 1.0 * k, 0.0, -0.8, 4.0, 1.7, 1.5, 0.0])
            scores.append(0.9)
        if 3 <= k <= 6:
            boxes.append([20.0, 6.0, -0.8, 4.0, 1.7, 1.5, 0.0])
            scores.append(0.8)
        if k == 8:
            boxes.append([-15.0, -9.0, -0.8, 1.0, 1.0, 1.5, 0.0])
            scores.append(0.3)
        dets.append(_det(boxes, scores))
    pts = [np.zeros((1, 4), dtype=np.float32) for _ in range(n)]
    labels = autolabel_scene(pts, detections=dets)
    spans = sorted((tr.frames[0], tr.frames[-1], int(tr.detected.sum()), tr.frames.size) for tr in labels.tracks)
    assert spans == [(0, 9, 8, 10), (3, 6, 4, 4), (8, 8, 1, 1)]
    a = next(tr for tr in labels.tracks if tr.frames.size == 10)
    assert not a.detected[4] and not a.detected[5] and a.moving
    assert a.boxes[4, 0] == pytest.approx(9.0, abs=0.3)  # the gap follows the drive
    clutter = next(tr for tr in labels.tracks if tr.frames.size == 1)
    assert clutter.confidence < min(tr.confidence for tr in labels.tracks if tr is not clutter)
    boxes, classes, conf, tids = labels.frame_boxes(4)
    assert len(boxes) == 2 and set(tids) == {a.track_id, next(tr.track_id for tr in labels.tracks if tr.frames[0] == 3)}
    with pytest.raises(InputError):
        autolabel_scene(pts, poses=[None] * 3, detections=dets)


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    """Six frames of a moving ego past a parked car, a car driving ahead and one coming the other way."""
    objects = [
        {"cls": "Car", "box": [14.0, 4.5, 4.2, 1.8, 1.5, 0.0]},
        {"cls": "Car", "box": [10.0, 0.0, 4.4, 1.8, 1.5, 0.0], "velocity": (10.0, 0.0)},
        {"cls": "Van", "box": [35.0, -3.5, 5.0, 2.0, 2.0, np.pi], "velocity": (-8.0, 0.0)},
    ]
    scene = scene_with_objects(objects, seed=0, n_frames=6, ego_speed=6.0)
    folder = tmp_path_factory.mktemp("street")
    write_json_scene(folder / "scene.json", scene, points_dir=folder / "points")
    return folder


def test_the_bench_on_a_synthetic_street(street):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["autolabel", "--data", str(street)]) == 0
    out = json.loads(printed.getvalue().strip().splitlines()[-1])
    keys = {"frames", "objects", "tracks", "ap_50", "ap_70", "per_class", "mean_iou", "recall_50", "recall_70",
            "heading_within_30", "id_switches", "fragments", "seconds_per_frame", "proposals_ap_50",
            "proposals_ap_70"}
    assert keys <= set(out)
    assert out["frames"] == 6 and out["objects"] >= 15 and out["reference_tracks"] == 3
    assert out["recall_50"] >= 0.9 and out["heading_within_30"] >= 0.9
    assert out["id_switches"] <= 1
    veh = out["per_class"]["vehicle"]
    assert veh["ap_50"] >= 0.8 and veh["ap_70"] >= veh["proposals_ap_70"] - 0.05


def test_detection_ap():
    # two references, three detections ranked: true, false, true -> (1 + 2/3) / 2
    assert bench.detection_ap(np.array([0.9, 0.8, 0.7]), np.array([1, 0, 1]), 2) == pytest.approx((1 + 2 / 3) / 2)
    assert bench.detection_ap(np.array([0.9, 0.8]), np.array([-1, 1]), 1) == pytest.approx(1.0)  # ignored
    assert bench.detection_ap(np.array([0.9]), np.array([1]), 4) == pytest.approx(0.25)  # misses count
    assert bench.detection_ap(np.zeros(0), np.zeros(0), 0) == 0.0


def test_a_rigid_object_is_as_long_as_most_of_its_frames_show_it():
    """The detections' boxes say 3.6 m, but the ego drove past: most frames' returns span 4.5 m."""
    n = 6
    boxes = np.tile([0.0, 6.0, -0.8, 3.6, 1.7, 1.5, 0.0], (n, 1))
    extents = np.array([[4.5, 0.9], [4.5, 0.9], [4.4, 1.0], [4.6, 0.9], [2.0, 1.6], [np.nan, np.nan]])
    ref = refine_track(boxes, np.full(n, 0.9), ["Car"] * n, extents=extents)
    assert ref.boxes[0, 3] == pytest.approx(np.nanpercentile(extents[:5, 0], 80), abs=1e-6)
    assert ref.boxes[0, 4] == pytest.approx(1.7)  # no frame shows it wider than its boxes
    # one frame's own returns of an object, along and across its box
    pts = np.array([[-1.9, 6.0, -0.8], [2.0, 6.3, -0.5], [0.5, 5.9, 0.2]])
    assert np.allclose(refine_mod.observed_extents(pts, boxes[0]), [3.9, 0.4])
    assert np.isnan(refine_mod.observed_extents(pts[:1], boxes[0])).all()


def test_a_track_around_the_sensor_is_the_scanner_s_own_vehicle():
    from sane.autolabel.pipeline import AutoTrack, around_the_sensor

    own = AutoTrack(1, np.arange(3), np.array([[0.4, 0.1, -1.0, 4.5, 1.9, 1.5, 0.0]] * 3), "Car", 0.9, False,
                    np.ones(3, dtype=bool))
    beside = AutoTrack(2, np.arange(3), np.array([[0.4, 2.6, -1.0, 4.5, 1.9, 1.5, 0.0]] * 3), "Car", 0.9, False,
                       np.ones(3, dtype=bool))
    assert around_the_sensor(own) and not around_the_sensor(beside)
