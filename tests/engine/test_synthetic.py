"""Synthetic LiDAR sequences: KITTI-like frames, exact labels, real occlusion, consistent motion."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from scipy.stats import spearmanr

import sane.synthetic.sequence
from sane.boxes import (
    kitti_camera_to_lidar,
    lidar_to_kitti_camera,
    points_in_box,
    points_in_boxes,
    to_box_frame,
    transform_boxes,
)
from sane.errors import InputError
from sane.scene import SCORED_CLASSES, Scene
from sane.synthetic import (
    ELEVATIONS_DEG,
    GROUND,
    SIZE_RANGES,
    SyntheticConfig,
    hand_placed_config,
    labels,
    make_scene,
    make_world,
    render,
    scene_with_objects,
)
from sane.synthetic.world import rects_overlap

FAST = dict(horizontal_resolution=0.4)  # ~57k rays instead of ~135k: same geometry, fewer columns
CAR = dict(l=4.2, w=1.8, h=1.5)


def car(x, y, yaw=0.0, **extra):
    return {"cls": "Car", "box": [x, y, 0.0, CAR["l"], CAR["w"], CAR["h"], yaw], **extra}


@pytest.fixture(scope="module")
def street():
    """A default-density street over 4 frames, with the ego vehicle turning."""
    return make_scene(SyntheticConfig(seed=5, n_frames=4, ego_yaw_rate=0.25, **FAST))


@pytest.fixture(scope="module")
def street_world():
    return make_world(SyntheticConfig(seed=5, n_frames=4, ego_yaw_rate=0.25, **FAST))


def to_world(boxes, pose):
    return transform_boxes(boxes, pose)


# --- shape of the output ---------------------------------------------------------------------


def test_scene_shape_and_conventions(street):
    assert isinstance(street, Scene)
    assert street.layout == "synthetic" and street.scene_id == "synthetic-5"
    assert street.has_poses and len(street.frames) == 4
    np.testing.assert_array_equal(street.frames[0].pose, np.eye(4))
    for k, f in enumerate(street.frames):
        assert f.index == k and f.frame_id == f"{k:06d}" and f.scene_id == "synthetic-5"
        assert f.timestamp == pytest.approx(0.1 * k)
        pts = f.points
        assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 4
        assert np.all(np.isfinite(pts))
        assert pts[:, 3].min() >= 0.0 and pts[:, 3].max() <= 1.0
        assert np.hypot(pts[:, 0], pts[:, 1]).max() <= 100.0 + 0.2
        lab = f.labels
        assert lab.boxes.dtype == np.float64 and lab.boxes.shape == (len(lab), 7)
        assert lab.track_ids.dtype == np.int64 and len(lab.classes) == len(lab)
        assert set(lab.classes) <= set(SCORED_CLASSES)
        assert np.all(lab.boxes[:, 6] >= -np.pi) and np.all(lab.boxes[:, 6] < np.pi)
        assert len(set(lab.track_ids.tolist())) == len(lab)
        assert f.pose.dtype == np.float64 and f.pose.shape == (4, 4)
        assert f.calib is not None
    assert len(street.frames[0].labels) >= 10  # a busy street
    assert {"Car", "Pedestrian"} <= set(street.frames[0].labels.classes)


def test_points_reload_after_drop(street):
    f = street.frames[1]
    first = f.points.copy()
    f.drop_points()
    np.testing.assert_array_equal(f.points, first)


def test_kitti_point_count_at_default_resolution():
    for seed in (0, 1):
        scene = make_scene(SyntheticConfig(seed=seed, n_frames=1))
        n = scene.frames[0].points.shape[0]
        assert 100_000 <= n <= 125_000, n


def test_sensor_beams_like_hdl64():
    assert ELEVATIONS_DEG.size == 64
    assert ELEVATIONS_DEG.max() == pytest.approx(2.0)
    assert ELEVATIONS_DEG.min() == pytest.approx(-24.8)
    scene = scene_with_objects([], **FAST, dropout=0.0, noise=0.0)
    p = scene.frames[0].points.astype(np.float64)
    el = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    # on empty flat ground only the beams below the horizon return, each on its own ring
    assert el.min() == pytest.approx(-24.8, abs=1e-3)
    rings = np.unique(np.round(el, 2))
    assert 50 <= rings.size <= 64


# --- determinism ---------------------------------------------------------------------------


def test_same_seed_same_arrays_and_different_seed_differs():
    cfg = SyntheticConfig(seed=11, n_frames=2, **FAST)
    a, b = make_scene(cfg), make_scene(cfg)
    for fa, fb in zip(a.frames, b.frames):
        np.testing.assert_array_equal(fa.points, fb.points)
        np.testing.assert_array_equal(fa.labels.boxes, fb.labels.boxes)
        np.testing.assert_array_equal(fa.labels.track_ids, fb.labels.track_ids)
        assert fa.labels.classes == fb.labels.classes
        np.testing.assert_array_equal(fa.pose, fb.pose)
    c = make_scene(cfg.replace(seed=12))
    assert not np.array_equal(a.frames[0].points[:1000], c.frames[0].points[:1000]) or (
        a.frames[0].points.shape != c.frames[0].points.shape
    )


def test_a_frame_renders_the_same_on_its_own():
    cfg = SyntheticConfig(seed=3, n_frames=3, **FAST)
    scene = make_scene(cfg)
    alone = render(make_world(cfg), 2)
    np.testing.assert_array_equal(alone.points, scene.frames[2].points)
    np.testing.assert_array_equal(alone.pose, scene.frames[2].pose)


# --- labels against points -----------------------------------------------------------------


def test_every_reference_box_holds_points(street):
    for f in street.frames:
        inside = points_in_boxes(f.points, f.labels.boxes)
        counts = inside.sum(axis=0)
        assert np.all(counts >= 1)
        assert np.all(counts >= f.labels.attrs["num_points"])
        assert np.all(f.labels.attrs["num_points"] >= 1)


def test_points_in_box_fall_with_range():
    counts = []
    for x in (8.0, 15.0, 25.0, 40.0, 60.0):
        s = scene_with_objects([car(x, 0.0)], dropout=0.0)
        f = s.frames[0]
        assert f.labels.classes == ["Car"]
        counts.append(int(points_in_box(f.points, f.labels.boxes[0]).sum()))
    assert all(a > b for a, b in zip(counts, counts[1:])), counts


def test_points_in_boxes_fall_with_range_on_a_street():
    ranges, counts = [], []
    for seed in (1, 2):
        f = make_scene(SyntheticConfig(seed=seed, n_frames=1, **FAST)).frames[0]
        b = f.labels.boxes
        vehicles = np.array([c in ("Car", "Van", "Truck") for c in f.labels.classes])
        ranges += np.hypot(b[vehicles, 0], b[vehicles, 1]).tolist()
        counts += points_in_boxes(f.points, b[vehicles]).sum(axis=0).tolist()
    rho, _ = spearmanr(ranges, counts)
    assert rho < -0.4, rho


def test_labelled_objects_match_the_world(street_world):
    w = street_world
    sweep = render(w, 0)
    lab = labels(w, 0, sweep)
    world_boxes = w.world_boxes(0)
    for box, cls, tid in zip(lab.boxes, lab.classes, lab.track_ids):
        (i,) = [j for j, o in enumerate(w.objects) if o.track_id == tid]
        assert w.objects[i].cls == cls
        np.testing.assert_allclose(to_world(box, sweep.pose)[0], world_boxes[i], atol=1e-9)
        lo = [r[0] for r in SIZE_RANGES[cls]]
        hi = [r[1] for r in SIZE_RANGES[cls]]
        assert np.all(box[3:6] >= lo) and np.all(box[3:6] <= hi)
        # the box stands on the ground under its centre
        bottom = world_boxes[i, 2] - world_boxes[i, 5] / 2
        assert bottom == pytest.approx(float(w.ground.height(*world_boxes[i, :2])), abs=1e-9)
    # objects that returned no point are left out
    seen = set(np.unique(sweep.object_index[sweep.object_index >= 0]).tolist())
    labelled = {i for i, o in enumerate(w.objects) if o.track_id in set(lab.track_ids.tolist())}
    assert labelled <= seen
    unseen = [o for i, o in enumerate(w.objects) if o.labelled and i not in seen]
    assert all(o.track_id not in lab.track_ids for o in unseen)


def test_objects_never_intersect(street_world):
    w = street_world
    for k in range(w.n_frames):
        b = w.world_boxes(k)
        rects = b[:, [0, 1, 3, 4, 6]]
        overlap = rects_overlap(rects[:, None], rects[None, :])
        np.fill_diagonal(overlap, False)
        assert not overlap.any()
        # and none stands on the ego vehicle
        ego = np.array([*w.ego_xy[k], 4.6, 1.9, w.ego_yaw[k]])
        assert not rects_overlap(rects, ego[None]).any()


# --- geometry of the returns -----------------------------------------------------------------


def test_ground_points_lie_on_the_height_field():
    for noise in (0.0, 0.02):
        w = make_world(SyntheticConfig(seed=4, n_frames=3, slope=0.04, bumps=0.2, noise=noise,
                                       ego_yaw_rate=0.3, **FAST))
        for k in (0, 2):
            s = render(w, k)
            g = s.object_index == GROUND
            assert g.sum() > 10_000
            p = s.points[g, :3].astype(np.float64) @ s.pose[:3, :3].T + s.pose[:3, 3]
            residual = p[:, 2] - w.ground.height(p[:, 0], p[:, 1])
            assert np.abs(residual).max() <= 5 * noise + 1e-4
            if noise:
                assert np.std(residual) > 0.1 * noise  # the noise is really there
        # the sensor rides 1.73 m above the ground
        for pose in w.poses:
            under = float(w.ground.height(pose[0, 3], pose[1, 3]))
            assert pose[2, 3] == pytest.approx(under + 1.73)


def test_box_returns_lie_on_faces_that_face_the_sensor():
    for x, y, yaw in ((10.0, 0.0, 0.0), (9.0, 4.0, 0.7), (-7.0, -5.0, 2.5)):
        misc = {"cls": "Misc", "box": [x, y, 0.0, 2.5, 1.6, 1.5, yaw]}
        f = scene_with_objects([misc], noise=0.0, dropout=0.0).frames[0]
        box = f.labels.boxes[0]
        assert points_in_box(f.points, box).sum() == f.labels.attrs["num_points"][0] > 200
        inside = points_in_box(f.points, box, margin=1e-4)  # float32 rounding straddles faces
        local = to_box_frame(f.points[inside], box)
        sensor = to_box_frame(np.zeros((1, 3)), box)[0]
        half = box[3:6] / 2
        on_visible_face = np.zeros(local.shape[0], dtype=bool)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                on = np.abs(local[:, axis] - sign * half[axis]) < 1e-4
                if sign * sensor[axis] > half[axis]:  # the sensor is outside this face's plane
                    on_visible_face |= on
        assert on_visible_face.all()


def test_range_noise_and_dropout():
    clean = scene_with_objects([car(10, 0)], noise=0.0, dropout=0.0, **FAST).frames[0].points
    dropped = scene_with_objects([car(10, 0)], noise=0.0, dropout=0.3, **FAST).frames[0].points
    assert dropped.shape[0] == pytest.approx(0.7 * clean.shape[0], rel=0.03)


def test_occlusion_behind_a_wall():
    wall = {"cls": "Wall", "box": [8.0, 0.0, 0.0, 0.5, 12.0, 4.0, 0.0]}
    hidden = car(14.0, 0.0)
    w = make_world(hand_placed_config(**FAST),
                   [wall, hidden])
    s = render(w, 0)
    assert not np.any(s.object_index == 1)  # the car returns nothing
    assert np.any(s.object_index == 0)
    assert len(labels(w, 0, s)) == 0
    # without the wall the same car is seen and labelled
    alone = scene_with_objects([hidden], **FAST).frames[0].labels
    assert alone.classes == ["Car"]


def test_partial_occlusion_by_a_nearer_car():
    near, far = car(8.0, 0.0), car(15.0, 0.3)
    both = scene_with_objects([near, far], dropout=0.0).frames[0]
    alone = scene_with_objects([far], dropout=0.0).frames[0]
    n_both = points_in_box(both.points, both.labels.boxes[-1]).sum() if len(both.labels) == 2 else 0
    n_alone = points_in_box(alone.points, alone.labels.boxes[0]).sum()
    assert n_both < 0.5 * n_alone


# --- motion and poses --------------------------------------------------------------------------


def _by_track(scene):
    tracks = {}
    for k, f in enumerate(scene.frames):
        world = transform_boxes(f.labels.boxes, f.pose)
        for box, cls, tid, vel in zip(world, f.labels.classes, f.labels.track_ids,
                                      f.labels.attrs["velocity"]):
            tracks.setdefault(int(tid), []).append((k, box, cls, vel))
    return tracks


def test_parked_objects_stay_put_in_the_world(street):
    tracks = _by_track(street)
    parked = [t for t in tracks.values() if len(t) >= 2 and np.allclose(t[0][3], 0.0)]
    assert len(parked) >= 3
    for track in parked:
        first = track[0][1]
        for _, box, cls, _ in track[1:]:
            assert cls == track[0][2]
            np.testing.assert_allclose(box[:6], first[:6], atol=1e-6)
            assert abs(np.angle(np.exp(1j * (box[6] - first[6])))) < 1e-6


def test_moving_objects_follow_their_velocity(street):
    tracks = _by_track(street)
    moving = [t for t in tracks.values() if len(t) >= 2 and np.linalg.norm(t[0][3]) > 0.5]
    assert len(moving) >= 3
    for track in moving:
        for (k0, b0, _, _), (k1, b1, _, v1) in zip(track, track[1:]):
            pose = street.frames[k1].pose
            v_world = pose[:2, :2] @ v1  # the attr is in the LiDAR axes of its frame
            np.testing.assert_allclose(b1[:2] - b0[:2], v_world * 0.1 * (k1 - k0), atol=1e-6)
            np.testing.assert_allclose(b1[3:6], b0[3:6])


def test_ego_motion_matches_speed_and_yaw_rate():
    s = scene_with_objects([], n_frames=6, ego_speed=10.0, ego_yaw_rate=0.5, **FAST)
    poses = np.array([f.pose for f in s.frames])
    yaws = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
    np.testing.assert_allclose(np.diff(yaws), 0.05, atol=1e-9)
    steps = np.linalg.norm(np.diff(poses[:, :2, 3], axis=0), axis=1)
    chord = 2 * 10.0 / 0.5 * np.sin(0.5 * 0.1 / 2)  # distance along the arc's chord per frame
    np.testing.assert_allclose(steps, chord, atol=1e-9)
    for p in poses:  # level sensor: rotation about z only
        np.testing.assert_allclose(p[2, :3], [0, 0, 1], atol=1e-12)


def test_track_ids_are_stable(street):
    tracks = _by_track(street)
    assert sum(len(t) == len(street.frames) for t in tracks.values()) >= 5
    for track in tracks.values():
        assert len({cls for _, _, cls, _ in track}) == 1


# --- hand-placed scenes ------------------------------------------------------------------------


def test_isolated_car():
    s = scene_with_objects([car(10.0, -1.0, 0.25)])
    f = s.frames[0]
    assert f.labels.classes == ["Car"] and f.labels.track_ids.tolist() == [0]
    np.testing.assert_allclose(f.labels.boxes[0], [10.0, -1.0, -1.73 + 0.75, 4.2, 1.8, 1.5, 0.25])
    assert f.labels.attrs["num_points"][0] > 500
    # nothing but the car and the ground
    non_ground = f.points[:, 2] > -1.73 + 0.1
    assert points_in_box(f.points[non_ground], f.labels.boxes[0], margin=0.1).all()


def test_two_parked_cars_half_a_metre_apart():
    a, b = car(12.0, 3.0), car(12.0 + 4.2 + 0.5, 3.0)
    f = scene_with_objects([a, b], dropout=0.0).frames[0]
    assert f.labels.track_ids.tolist() == [0, 1]
    gap = f.labels.boxes[1, 0] - f.labels.boxes[1, 3] / 2 - (f.labels.boxes[0, 0] + 2.1)
    assert gap == pytest.approx(0.5)
    inside = points_in_boxes(f.points, f.labels.boxes)
    assert inside.sum(axis=0).min() > 100
    assert not np.any(inside.all(axis=1))  # the boxes share no point


def test_moving_car_while_the_ego_turns():
    s = scene_with_objects([car(15.0, -3.5, velocity=(8.0, 0.0))], n_frames=10, ego_speed=6.0,
                           ego_yaw_rate=0.3, **FAST)
    assert len(s.frames) == 10
    start = np.array([15.0, -3.5])
    yaws = []
    for k, f in enumerate(s.frames):
        assert f.labels.classes == ["Car"]
        world = transform_boxes(f.labels.boxes, f.pose)[0]
        np.testing.assert_allclose(world[:2], start + np.array([8.0, 0.0]) * 0.1 * k, atol=1e-9)
        yaws.append(f.labels.boxes[0, 6])
    # seen from the turning sensor the car's heading rotates the other way
    np.testing.assert_allclose(np.diff(yaws), -0.03, atol=1e-9)


def test_background_objects_are_not_labelled():
    objs = [
        {"cls": "Wall", "box": [0.0, 9.0, 0.0, 20.0, 0.5, 5.0, 0.0]},
        {"cls": "Pole", "box": [6.0, -4.0, 0.0, 0.2, 0.2, 6.0, 0.0], "sign_side": 1},
        {"cls": "Tree", "box": [10.0, -7.0, 0.0, 4.0, 4.0, 6.0, 0.0]},
        {"cls": "Bush", "box": [6.0, 5.0, 0.0, 2.0, 1.5, 1.0, 0.0]},
        {"cls": "Pedestrian", "box": [7.0, 2.0, 0.0, 0.7, 0.6, 1.8, 1.0]},
        {"cls": "Cyclist", "box": [9.0, -2.0, 0.0, 1.8, 0.6, 1.7, 0.0]},
    ]
    w = make_world(hand_placed_config(**FAST), objs)
    s = render(w, 0)
    for i in range(len(objs)):
        assert np.any(s.object_index == i), objs[i]["cls"]
    lab = labels(w, 0, s)
    assert lab.classes == ["Pedestrian", "Cyclist"] and lab.track_ids.tolist() == [0, 1]


def test_random_objects_avoid_hand_placed_ones():
    big = {"cls": "Truck", "box": [20.0, 5.25 + 1.75, 0.0, 10.0, 2.5, 3.3, np.pi]}
    w = make_world(SyntheticConfig(seed=2, n_frames=3, **FAST), [big])
    assert w.objects[0].cls == "Truck" and w.objects[0].track_id == 0
    for k in range(3):
        b = w.world_boxes(k)[:, [0, 1, 3, 4, 6]]
        assert not rects_overlap(b[1:], b[0][None]).any()


def test_docstring_examples():
    failures, tried = doctest.testmod(sane.synthetic.sequence, verbose=False)[:2]
    assert tried >= 5 and failures == 0


# --- camera ----------------------------------------------------------------------------------


def test_kitti_like_camera_sees_the_front():
    s = scene_with_objects([car(12.0, 1.0), car(-12.0, 1.0)], **FAST)
    f = s.frames[0]
    cal = f.calib
    R = cal.rect_from_velo[:3, :3]
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, 1])  # camera z = lidar x
    np.testing.assert_allclose(R @ [0, 1, 0], [-1, 0, 0])  # camera x = -lidar y
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -1, 0])  # camera y = -lidar z
    centres = f.labels.boxes[:, :3]
    assert cal.in_image(centres).tolist() == [True, False]
    loc, hwl, ry = lidar_to_kitti_camera(f.labels.boxes, cal.rect_from_velo)
    np.testing.assert_allclose(kitti_camera_to_lidar(loc, hwl, ry, cal.rect_from_velo),
                               f.labels.boxes, atol=1e-9)
    front = f.points[:, 0] > 5
    assert cal.in_image(f.points[front]).mean() > 0.3


# --- refusals ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes",
    [dict(n_frames=0), dict(dropout=1.0), dict(n_cars=-1), dict(horizontal_resolution=0.0),
     dict(seed=-1), dict(bumps=5.0), dict(no_such_field=1), dict(n_cars=1.5),
     dict(noise=float("nan"))],
)
def test_bad_config_is_refused(changes):
    with pytest.raises(InputError):
        make_scene(SyntheticConfig(n_frames=1, **FAST), **changes)


@pytest.mark.parametrize(
    "obj",
    [{"cls": "Spaceship", "box": [1, 2, 0, 1, 1, 1, 0]}, {"cls": "Car", "box": [1, 2, 3]},
     {"cls": "Car", "box": [5, 0, 0, -4, 1.8, 1.5, 0]}, {"box": [5, 0, 0, 4, 1.8, 1.5, 0]},
     {"cls": "Car", "box": [5, 0, 0, 4, 1.8, 1.5, 0], "velocity": (1.0,)}],
)
def test_bad_objects_are_refused(obj):
    with pytest.raises(InputError):
        scene_with_objects([obj], **FAST)
