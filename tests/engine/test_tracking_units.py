"""Unit tests of guided tracking on hand-made boxes and points: filter, search, backtracking."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import points_in_box, rotation_z, transform_boxes, wrap_yaw
from sane.errors import InputError
from sane.iou import bev_iou, boxes_overlap
from sane.tracking import (
    MotionModel,
    Observation,
    TrackingParams,
    backtrack,
    greedy_search,
    motion_only,
    predict_boxes,
    resample_path,
    track_next_frame,
)


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation_z(yaw)
    t[:3, 3] = [x, y, 0.0]
    return t


def _ego_pose(k: int) -> np.ndarray:
    """An ego vehicle driving 1 m per frame while turning left 0.05 rad per frame."""
    return _pose(1.0 * k, 0.03 * k * k, 0.05 * k)


def _block(box, n=600, seed=0, ground=True) -> np.ndarray:
    """Points filling a box's outer shell (like LiDAR returns of its sides), plus a flat ground."""
    rng = np.random.default_rng(seed)
    box = np.asarray(box, dtype=np.float64)
    l, w, h = box[3:6]
    local = rng.uniform([-l / 2, -w / 2, -h / 2], [l / 2, w / 2, h / 2], size=(n, 3))
    side = rng.integers(0, 2, n)  # push every point onto a long or a short face
    local[side == 0, 0] = np.sign(local[side == 0, 0]) * l / 2 * 0.98
    local[side == 1, 1] = np.sign(local[side == 1, 1]) * w / 2 * 0.98
    pts = local @ rotation_z(box[6]).T + box[:3]
    if ground:
        g = np.column_stack(
            [
                rng.uniform(box[0] - 10, box[0] + 10, 4000),
                rng.uniform(box[1] - 10, box[1] + 10, 4000),
                np.full(4000, box[2] - h / 2),
            ]
        )
        pts = np.vstack([pts, g])
    return np.column_stack([pts, np.zeros(len(pts))]).astype(np.float32)


# --- Kalman filter ----------------------------------------------------------------------------


def test_constant_velocity_is_recovered():
    v = np.array([6.0, -1.5])
    model = MotionModel(TrackingParams())
    for k in range(8):
        box = [20 + v[0] * 0.1 * k, 3 + v[1] * 0.1 * k, -0.9, 4.2, 1.8, 1.5, 0.2]
        model.update(box, 0.1 * k)
    np.testing.assert_allclose(model.velocity, v, atol=0.05)
    pred, std = model.predict(0.8)
    np.testing.assert_allclose(pred[:2], [20 + v[0] * 0.8, 3 + v[1] * 0.8], atol=0.02)
    assert std < 0.2


def test_yaw_rate_is_recovered():
    model = MotionModel(TrackingParams(yaw_rate=True))
    for k in range(8):
        model.update([k * 0.5, 0, 0, 4, 2, 1.5, wrap_yaw(3.0 + 0.04 * k)], 0.1 * k)  # crosses pi
    pred, _ = model.predict(0.8)
    assert abs(wrap_yaw(pred[6] - (3.0 + 0.04 * 8))) < 0.005
    still = MotionModel(TrackingParams(yaw_rate=False))
    for k in range(8):
        still.update([k * 0.5, 0, 0, 4, 2, 1.5, 3.0 + 0.04 * k], 0.1 * k)
    assert abs(wrap_yaw(still.predict(0.8)[0][6] - (3.0 + 0.04 * 8))) > 0.02


def test_missing_poses_fall_back_to_the_sensor_frame():
    boxes = [np.array([10.0 + k, 0, 0, 4, 2, 1.5, 0]) for k in range(3)]
    hist = [[Observation(boxes[0], None, np.eye(4)), Observation(boxes[1], None, None)]]
    pred = predict_boxes(boxes[2], hist, np.eye(4), _pose(50, 0, 1.0))[0]  # pose ignored
    assert pred[0] == pytest.approx(13.0, abs=0.05)


def test_one_box_predicts_standstill_with_wide_uncertainty():
    model = MotionModel(TrackingParams())
    model.update([5, 1, -1, 4, 2, 1.5, 0.5], 0.0)
    pred, std = model.predict(0.1)
    np.testing.assert_allclose(pred, [5, 1, -1, 4, 2, 1.5, 0.5])
    assert std > 0.5  # the velocity is unknown


def test_irregular_timestamps_are_used():
    boxes = [np.array([10.0 * t, 0, 0, 4, 2, 1.5, 0]) for t in (0.0, 0.1, 0.3)]
    hist = [[Observation(boxes[0], 0.0), Observation(boxes[1], 0.1)]]
    pred = predict_boxes(boxes[2], hist, time_prev=0.3, time_next=0.5)
    assert pred[0, 0] == pytest.approx(5.0, abs=0.05)  # 10 m/s for 0.2 s from x = 3


def test_world_frame_removes_ego_motion():
    """A parked car seen from a turning ego vehicle: the world-frame filter keeps it parked."""
    world = np.array([[25.0, 6.0, -0.9, 4.0, 1.8, 1.5, 1.0]])
    obs = [
        Observation(transform_boxes(world, np.linalg.inv(_ego_pose(k)))[0], 0.1 * k, _ego_pose(k))
        for k in range(4)
    ]
    truth = transform_boxes(world, np.linalg.inv(_ego_pose(4)))[0]
    pred = predict_boxes(obs[-1].box, [obs[:-1]], _ego_pose(3), _ego_pose(4),
                         time_prev=0.3, time_next=0.4)[0]
    np.testing.assert_allclose(pred[:3], truth[:3], atol=1e-6)
    assert abs(wrap_yaw(pred[6] - truth[6])) < 1e-9
    # without poses the same boxes are extrapolated in the sensor frame, and miss
    sensor = predict_boxes(obs[-1].box, [[Observation(o.box, o.time) for o in obs[:-1]]])[0]
    assert np.hypot(*(sensor[:2] - truth[:2])) > 0.1


def test_world_frame_moving_car_from_moving_ego():
    v = np.array([-8.0, 0.5])  # oncoming car in world coordinates
    world = [np.array([40 + v[0] * 0.1 * k, 4 + v[1] * 0.1 * k, -0.9, 4, 1.8, 1.5, np.pi])
             for k in range(6)]
    obs = [Observation(transform_boxes(world[k], np.linalg.inv(_ego_pose(k)))[0], None,
                       _ego_pose(k)) for k in range(5)]
    pred = predict_boxes(obs[-1].box, [obs[:-1]], _ego_pose(4), _ego_pose(5))[0]
    truth = transform_boxes(world[5], np.linalg.inv(_ego_pose(5)))[0]
    assert bev_iou(pred, truth) > 0.95


def test_flipped_heading_keeps_latest_convention():
    model = MotionModel(TrackingParams())
    model.update([0, 0, 0, 4, 2, 1.5, 0.0], 0.0)
    model.update([0.5, 0, 0, 4, 2, 1.5, np.pi - 1e-3], 0.1)  # same box, heading flipped
    pred, _ = model.predict(0.2)
    assert abs(wrap_yaw(pred[6] - (np.pi - 1e-3))) < 0.1
    assert pred[0] == pytest.approx(1.0, abs=0.05)


def test_history_may_repeat_the_current_box():
    boxes = [np.array([k * 0.5, 0, 0, 4, 2, 1.5, 0]) for k in range(4)]
    a = predict_boxes(boxes[-1], [boxes[:-1]])
    b = predict_boxes(boxes[-1], [boxes])  # history that already ends with frame t
    np.testing.assert_allclose(a, b)


def test_bad_inputs_raise_input_error():
    with pytest.raises(InputError):
        predict_boxes(np.zeros((2, 7)), [None])
    with pytest.raises(InputError):
        predict_boxes(np.zeros((1, 6)))
    with pytest.raises(InputError):
        track_next_frame(np.zeros((1, 7)), None, np.zeros((5, 3)), method="teleport")
    with pytest.raises(InputError):
        track_next_frame([[0, 0, 0, 4, 2, 1.5, 0]], None, np.zeros(5))


# --- greedy search ----------------------------------------------------------------------------


def test_greedy_search_finds_the_block():
    truth = np.array([12.0, -3.0, -0.95, 4.2, 1.8, 1.5, 0.4])
    pts = _block(truth)
    start = truth.copy()
    start[:2] += [0.6, -0.45]
    params = TrackingParams()
    res = greedy_search(pts, start, params)
    assert not res.fell_back
    assert bev_iou(res.box, truth) > 0.9
    np.testing.assert_allclose(res.path[0], start)
    np.testing.assert_allclose(res.path[-1], res.box)
    # the refinement pass (much smaller padding and stride) then lands on the faces
    fine = greedy_search(pts, res.box, params, padding=params.refine_padding,
                         stride=params.refine_stride)
    above_ground = points_in_box(pts[:, :3], truth) & (pts[:, 2] > truth[2] - 0.5)
    assert fine.count >= 0.98 * above_ground.sum()
    assert bev_iou(fine.box, truth) > 0.95


def test_greedy_search_with_yaw_offsets():
    truth = np.array([8.0, 4.0, -0.95, 4.2, 1.8, 1.5, 0.2])
    pts = _block(truth, n=1200)
    start = truth.copy()
    start[0] += 0.3
    start[6] += 0.1
    res = greedy_search(pts, start, TrackingParams(yaw_offsets=(-0.1, -0.05, 0.05, 0.1)))
    assert abs(wrap_yaw(res.box[6] - truth[6])) < 0.06
    assert bev_iou(res.box, truth) > 0.85


def test_greedy_search_falls_back_without_points():
    start = np.array([30.0, 0.0, -0.9, 4.0, 1.8, 1.5, 0.0])
    ground_only = _block(np.array([10.0, 0.0, -0.9, 4.0, 1.8, 1.5, 0.0]))[600:]
    res = greedy_search(ground_only, start, TrackingParams())
    assert res.fell_back
    np.testing.assert_array_equal(res.box, start)


def test_ground_points_do_not_attract_the_box():
    """A box over flat ground only, beside a real block: the ground must not hold it."""
    truth = np.array([10.0, 0.0, -0.95, 4.0, 1.8, 1.5, 0.0])
    pts = _block(truth)
    start = truth.copy()
    start[0] += 0.8
    res = greedy_search(pts, start, TrackingParams())
    assert bev_iou(res.box, truth) > 0.85


# --- backtracking -----------------------------------------------------------------------------


def test_resample_path_keeps_nodes_and_step():
    path = np.array([[0, 0, 0, 4, 2, 1, 0], [1, 0, 0, 4, 2, 1, 0], [1, 0.5, 0, 4, 2, 1, 0.2]])
    dense = resample_path(path, 0.1)
    steps = np.hypot(*np.diff(dense[:, :2], axis=0).T)
    assert steps.max() <= 0.1 + 1e-9
    for node in path:
        assert np.any(np.all(np.isclose(dense, node), axis=1))


def test_backtracking_resolves_a_constructed_overlap():
    a = np.array([[0.7, 0, 0, 4, 2, 1.5, 0], [1.0, 0, 0, 4, 2, 1.5, 0]])  # moved 0.3
    b = np.array([[6, 0.3, 0, 4, 2, 1.5, 0.3], [4.4, 0, 0, 4, 2, 1.5, 0.1]])  # moved 1.6
    boxes, idx = backtrack([a, b])
    assert not boxes_overlap(boxes).any()
    np.testing.assert_allclose(boxes[0], a[-1])  # the one that moved less stays
    assert 0 < idx[1] < len(resample_path(b, TrackingParams().backtrack_step)) - 1


def test_backtracking_never_moves_fixed_boxes():
    locked = np.array([[3.0, 0, 0, 4, 2, 1.5, 0]])
    a = np.array([[-2.0, 0, 0, 4, 2, 1.5, 0], [0.5, 0, 0, 4, 2, 1.5, 0]])
    boxes, _ = backtrack([a], fixed=locked)
    assert not boxes_overlap(np.vstack([boxes, locked])).any()
    assert boxes[0, 0] <= -1.0 + 1e-9


def test_backtracking_leaves_unseparable_starts():
    a = np.array([[0, 0, 0, 4, 2, 1.5, 0]])
    b = np.array([[1, 0, 0, 4, 2, 1.5, 0]])
    boxes, idx = backtrack([a, b])  # both already at their start: nothing to walk back
    np.testing.assert_allclose(boxes, np.vstack([a, b]))
    assert list(idx) == [0, 0]


# --- whole frame ------------------------------------------------------------------------------


def test_locked_box_stays_and_blocks():
    truth = np.array([10.0, 0.0, -0.95, 4.0, 1.8, 1.5, 0.0])
    pts = _block(truth)
    locked_box = np.array([10.6, 2.0, -0.95, 4.0, 1.8, 1.5, 0.0])  # beside the block, overlapping
    prev = np.array([[9.3, 0.2, -0.95, 4.0, 1.8, 1.5, 0.0], locked_box])
    out = track_next_frame(prev, None, pts, params=TrackingParams(), locked=[1])
    np.testing.assert_array_equal(out[1], locked_box)
    assert not boxes_overlap(out).any()
    out_m = motion_only(prev, None, locked=np.array([False, True]))
    np.testing.assert_array_equal(out_m[1], locked_box)


def test_copy_and_motion_methods():
    prev = np.array([[5.0, 1.0, -1.0, 4, 2, 1.5, 0.3]])
    hist = [[np.array([4.0, 1.0, -1.0, 4, 2, 1.5, 0.3])]]
    copied = track_next_frame(prev, hist, np.zeros((0, 4)), method="copy")
    np.testing.assert_array_equal(copied, prev)
    mot = track_next_frame(prev, hist, np.zeros((0, 4)), method="motion")
    assert mot[0, 0] == pytest.approx(6.0, abs=0.05)
    guided = track_next_frame(prev, hist, np.zeros((0, 4)), method="guided")
    np.testing.assert_allclose(guided, mot)  # no points: the prediction stands


def test_empty_frame():
    out = track_next_frame(np.zeros((0, 7)), [], np.zeros((10, 4)))
    assert out.shape == (0, 7)


def test_point_grid_crops_like_a_full_mask():
    from sane.tracking.pointgrid import PointGrid

    rng = np.random.default_rng(3)
    pts = rng.uniform([-60, -40, -3], [60, 40, 2], size=(20000, 3)).astype(np.float32)
    plain, grid = PointGrid(pts, use_grid=False), PointGrid(pts, use_grid=True)
    for _ in range(50):
        c, half, z0 = rng.uniform(-70, 70, 2), rng.uniform(0.2, 8), rng.uniform(-3, 1)
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        inside = (np.abs(x - c[0]) <= half) & (np.abs(y - c[1]) <= half)
        want = pts[inside & (z >= z0) & (z <= z0 + 1)]
        for g in (plain, grid):
            got = g.crop(c, half, z0, z0 + 1)
            assert got.shape == want.shape
            np.testing.assert_allclose(np.sort(got, axis=0), np.sort(want, axis=0))
    assert PointGrid(np.zeros((0, 4)), use_grid=True).crop([0, 0], 1.0).shape == (0, 3)


def test_bad_params_raise_input_error():
    with pytest.raises(InputError):
        TrackingParams(stride=0)
    with pytest.raises(InputError):
        TrackingParams(padding=-1)
    assert TrackingParams(yaw_offsets=[0.1]).yaw_offsets == (0.1,)
