"""Long carries: heading re-estimation, direction of travel, rigid size, backward carry, carry to
the end (synthetic scenes from sane.synthetic and hand-made points)."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import points_in_box, rotation_z, wrap_yaw
from sane.errors import InputError
from sane.iou import bev_iou
from sane.synthetic import scene_with_objects
from sane.tracking import Observation, TrackingParams, predict_boxes, track_next_frame
from sane.tracking.carry import STOP_REASONS, carry_to_end
from sane.tracking.heading import closeness_scores, fit_heading, travel_heading
from sane.tracking.size import apply_track_size, best_seen_order, box_point_counts, track_size


def _shell(box, n=800, seed=0) -> np.ndarray:
    """Points on the two faces of a box that a sensor at the origin sees (an L), no ground."""
    rng = np.random.default_rng(seed)
    box = np.asarray(box, dtype=np.float64)
    l, w, h = box[3:6]
    u = rng.uniform(-l / 2, l / 2, n // 2)
    v = rng.uniform(-w / 2, w / 2, n // 2)
    z = rng.uniform(-h / 2, h / 2, n)
    side = np.column_stack([u, np.full(u.size, -w / 2)])  # the long face towards the sensor
    rear = np.column_stack([np.full(v.size, -l / 2), v])  # the rear face
    local = np.vstack([side, rear])
    xy = local @ rotation_z(box[6])[:2, :2].T + box[:2]
    return np.column_stack([xy, z + box[2], np.zeros(n)]).astype(np.float32)


# --- heading ------------------------------------------------------------------------------------


def test_closeness_peaks_at_the_true_heading():
    box = np.array([12.0, -4.0, 0.0, 4.4, 1.8, 1.5, 0.3])
    xy = _shell(box)[:, :2].astype(np.float64) - box[:2]
    yaws = 0.3 + np.linspace(-0.2, 0.2, 41)
    assert abs(yaws[np.argmax(closeness_scores(xy, yaws))] - 0.3) <= 0.011


@pytest.mark.parametrize("offset", [-0.15, -0.08, 0.08, 0.15])
def test_fit_heading_turns_a_box_back_onto_its_points(offset):
    true = np.array([12.0, -4.0, 0.0, 4.4, 1.8, 1.5, 0.3])
    pts = _shell(true)
    guess = true.copy()
    guess[6] += offset
    yaw, sure = fit_heading(pts, guess, TrackingParams())
    assert sure
    assert abs(wrap_yaw(yaw - true[6])) < 0.02


def test_fit_heading_refuses_what_it_cannot_tell():
    params = TrackingParams()
    ped = np.array([8.0, 2.0, 0.0, 0.8, 0.7, 1.75, 0.0])
    assert fit_heading(_shell(ped), ped, params) == (0.0, False)  # no faces: a pedestrian
    car = np.array([12.0, -4.0, 0.0, 4.4, 1.8, 1.5, 0.3])
    few = _shell(car, n=20)
    assert fit_heading(few, car, params)[1] is False  # too few points
    far_off = car.copy()
    far_off[6] += 0.6  # the true heading lies outside the motion-constrained window
    yaw, sure = fit_heading(_shell(car), far_off, params)
    assert not sure and yaw == far_off[6]


def test_travel_heading_turns_boxes_that_drive_backwards():
    yaw = np.array([np.pi - 0.1, 0.1, np.pi, 0.0])
    vel = np.array([[5.0, 0.0], [5.0, 0.0], [0.5, 0.0], [-6.0, 0.0]])
    out = travel_heading(yaw, vel, min_speed=2.0)
    assert abs(wrap_yaw(out[0] - (-0.1))) < 1e-9  # flipped to face its travel
    assert out[1] == yaw[1]  # already forwards
    assert out[2] == yaw[2]  # too slow to tell: the convention stays
    assert abs(wrap_yaw(out[3] - np.pi)) < 1e-9


@pytest.fixture(scope="module")
def straight_scene():
    # a car at 8 m/s seen from an ego that drives and turns: the world frame matters
    return scene_with_objects(
        [{"cls": "Car", "box": [15, -3.5, 0, 4.4, 1.8, 1.5, 0], "velocity": (8.0, 0.0)}],
        n_frames=11, ego_speed=6.0, ego_yaw_rate=0.3,
    )


def _chain(scene, start_box, params, frames, start_std=None):
    """Carry one box through ``frames`` (indices, in visiting order) with no correction."""
    f0 = scene.frames[frames[0]]
    prev, hist, out = np.asarray(start_box, float)[None], [[]], []
    fp = f0
    for n, k in enumerate(frames[1:]):
        f = scene.frames[k]
        pred = track_next_frame(prev, hist, f.points, fp.pose, f.pose, params, time_prev=fp.timestamp,
                                time_next=f.timestamp, prev_std=start_std if n == 0 else params.proposal_std)
        hist[0].append(Observation(prev[0], fp.timestamp, fp.pose, start_std if n == 0 else params.proposal_std))
        out.append((k, pred[0]))
        prev, fp = pred, f
    return out


def _ref(scene, k):
    return scene.frames[k].labels.boxes[0]


def test_a_skewed_start_box_is_turned_onto_the_car(straight_scene):
    """A start box 0.15 rad off: the heading fit turns it back; without it the error stays."""
    sc = straight_scene
    start = _ref(sc, 0).copy()
    start[6] += 0.15
    frames = list(range(11))
    fitted = _chain(sc, start, TrackingParams(), frames)
    kept = _chain(sc, start, TrackingParams(heading=False), frames)
    err_fit = [abs(wrap_yaw(b[6] - _ref(sc, k)[6])) for k, b in fitted]
    err_kept = [abs(wrap_yaw(b[6] - _ref(sc, k)[6])) for k, b in kept]
    assert max(err_fit[-3:]) < 0.05, np.round(err_fit, 3)
    assert min(err_kept[-3:]) > 0.1, np.round(err_kept, 3)
    assert min(bev_iou(b, _ref(sc, k)) for k, b in fitted[-3:]) > 0.85


def test_the_direction_of_travel_decides_the_front(straight_scene):
    """Annotated backwards (yaw + pi) on three frames, the car drives forwards: the carried box
    faces the way it drives."""
    sc = straight_scene
    hist = []
    for k in (0, 1):
        b = _ref(sc, k).copy()
        b[6] = wrap_yaw(b[6] + np.pi)
        hist.append(Observation(b, sc.frames[k].timestamp, sc.frames[k].pose))
    prev = _ref(sc, 2).copy()
    prev[6] = wrap_yaw(prev[6] + np.pi)
    f2, f3 = sc.frames[2], sc.frames[3]
    out = track_next_frame(prev[None], [hist], f3.points, f2.pose, f3.pose, TrackingParams(),
                           time_prev=f2.timestamp, time_next=f3.timestamp)
    assert abs(wrap_yaw(out[0, 6] - _ref(sc, 3)[6])) < 0.1
    # the motion model alone keeps the history's convention
    mot = track_next_frame(prev[None], [hist], f3.points, f2.pose, f3.pose, TrackingParams(), method="motion",
                           time_prev=f2.timestamp, time_next=f3.timestamp)
    assert abs(wrap_yaw(mot[0, 6] - _ref(sc, 3)[6])) > 3.0


def test_a_rigid_box_keeps_its_size_exactly(straight_scene):
    sc = straight_scene
    start = _ref(sc, 0).copy()
    start[3:6] = [4.1, 1.7, 1.45]
    for _, box in _chain(sc, start, TrackingParams(), list(range(6))):
        assert np.array_equal(box[3:6], start[3:6])
    sizes = np.array([[4.4, 1.8, 1.5]])
    f0, f1 = sc.frames[0], sc.frames[1]
    out = track_next_frame(start[None], None, f1.points, f0.pose, f1.pose, sizes=sizes,
                           time_prev=f0.timestamp, time_next=f1.timestamp)
    assert np.array_equal(out[0, 3:6], sizes[0])
    with pytest.raises(InputError):
        track_next_frame(start[None], None, f1.points, sizes=np.ones((2, 3)))


def test_step_info_reports_points_and_shift(straight_scene):
    sc = straight_scene
    f0, f1 = sc.frames[0], sc.frames[1]
    out, info = track_next_frame(_ref(sc, 0)[None], None, f1.points, f0.pose, f1.pose, return_info=True,
                                 time_prev=f0.timestamp, time_next=f1.timestamp)
    assert info.counts[0] == points_in_box(f1.points[:, :3], out[0]).sum() or info.counts[0] > 50
    assert info.counts[0] > 50 and not info.fell_back[0]
    assert info.shift[0] == pytest.approx(np.hypot(*(out[0, :2] - info.predicted[0, :2])))


# --- backward -----------------------------------------------------------------------------------


def test_motion_model_runs_backward_in_time():
    """History visited later-to-earlier (times decreasing): the prediction lies further back."""
    hist = [Observation([13.0, 0, 0, 4, 2, 1.5, 0], 0.3), Observation([12.0, 0, 0, 4, 2, 1.5, 0], 0.2)]
    out = predict_boxes(np.array([[11.0, 0, 0, 4, 2, 1.5, 0]]), [hist], time_prev=0.1, time_next=0.0)
    assert out[0, 0] == pytest.approx(10.0, abs=0.05)
    # without times, the direction of the visit still tells which way "next" lies
    hist = [Observation([13.0, 0, 0, 4, 2, 1.5, 0]), Observation([12.0, 0, 0, 4, 2, 1.5, 0])]
    out = predict_boxes(np.array([[11.0, 0, 0, 4, 2, 1.5, 0]]), [hist])
    assert out[0, 0] == pytest.approx(10.0, abs=0.05)


def test_backward_carry_is_as_good_as_forward(straight_scene):
    """From the last frame back to the first, ego turning: every box keeps IoU >= 0.85."""
    sc = straight_scene
    back = _chain(sc, _ref(sc, 10), TrackingParams(), list(range(10, -1, -1)))
    fwd = _chain(sc, _ref(sc, 0), TrackingParams(), list(range(11)))
    ib = [bev_iou(b, _ref(sc, k)) for k, b in back]
    iff = [bev_iou(b, _ref(sc, k)) for k, b in fwd]
    assert min(ib) >= 0.85, np.round(ib, 3)
    assert np.mean(ib) >= np.mean(iff) - 0.05


# --- carry to the end ---------------------------------------------------------------------------


def _frames(scene, order, hide_from=None):
    """Frame items for ``carry_to_end``; from position ``hide_from`` on the car's points are gone."""
    for n, k in enumerate(order):
        f = scene.frames[k]
        pts = f.points
        if hide_from is not None and n >= hide_from:
            pts = pts[~points_in_box(pts[:, :3], f.labels.boxes[0], margin=0.3)]
        yield {"points": (lambda p=pts: p), "pose": f.pose, "time": f.timestamp}


def test_carry_to_end_runs_out_of_frames(straight_scene):
    sc = straight_scene
    f0 = sc.frames[0]
    res = carry_to_end(_ref(sc, 0)[None], _frames(sc, range(1, 11)), pose_start=f0.pose, time_start=f0.timestamp)
    assert res.reasons == ["end"] and res.carried[0] == 10 and res.frames == 10
    assert res.stopped_at[0] == 10
    ious = [bev_iou(b, _ref(sc, k)) for k, b in zip(range(1, 11), res.track_boxes(0))]
    assert min(ious) > 0.85
    assert np.all(res.counts[:, 0] > 10)


def test_carry_to_end_stops_where_the_object_leaves(straight_scene):
    sc = straight_scene
    f0 = sc.frames[0]
    res = carry_to_end(_ref(sc, 0)[None], _frames(sc, range(1, 11), hide_from=4),
                       pose_start=f0.pose, time_start=f0.timestamp)
    assert res.reasons == ["left"]
    assert res.carried[0] == 4 and res.stopped_at[0] == 4
    assert np.all(np.isnan(res.boxes[4:, 0]))
    assert "points" in res.messages[0]


def test_carry_to_end_stops_out_of_range_and_backward(straight_scene):
    sc = straight_scene
    f10 = sc.frames[10]
    r10 = float(np.hypot(*_ref(sc, 10)[:2]))
    r5 = float(np.hypot(*_ref(sc, 5)[:2]))
    assert r5 < r10  # the car is nearer earlier: carried backward, it comes into range
    res = carry_to_end(_ref(sc, 10)[None], _frames(sc, range(9, -1, -1)), pose_start=f10.pose,
                       time_start=f10.timestamp, params=TrackingParams(stop_max_range=r10 + 1.0))
    assert res.reasons == ["end"]  # backward, the car gets nearer: never out of range
    ious = [bev_iou(b, _ref(sc, k)) for k, b in zip(range(9, -1, -1), res.track_boxes(0))]
    assert min(ious) > 0.85
    params = TrackingParams(stop_max_range=(r5 + r10) / 2)
    f0 = sc.frames[0]
    far = [{"points": sc.frames[k].points, "pose": sc.frames[k].pose, "time": sc.frames[k].timestamp}
           for k in range(1, 11)]
    res = carry_to_end(_ref(sc, 0)[None], far, pose_start=f0.pose, time_start=f0.timestamp, params=params)
    assert res.reasons == ["out_of_range"]
    kept = res.track_boxes(0)
    assert np.all(np.hypot(kept[:, 0], kept[:, 1]) <= params.stop_max_range)
    assert set(res.reasons) <= set(STOP_REASONS)


def test_carry_to_end_stops_at_max_frames_and_checks_input(straight_scene):
    sc = straight_scene
    res = carry_to_end(_ref(sc, 0)[None], _frames(sc, range(1, 11)), max_frames=3,
                       pose_start=sc.frames[0].pose, time_start=sc.frames[0].timestamp)
    assert res.frames == 3 and res.carried[0] == 3
    with pytest.raises(InputError):
        carry_to_end(_ref(sc, 0)[None], [], method="copy")
    with pytest.raises(InputError):
        carry_to_end(_ref(sc, 0)[None], [object()])


# --- one size per track -------------------------------------------------------------------------


def test_track_size_comes_from_the_best_seen_frames():
    boxes = np.array([
        [40, 0, 0, 3.2, 1.5, 1.3, 0],  # far, few points: too short
        [12, 0, 0, 4.4, 1.8, 1.5, 0],
        [10, 0, 0, 4.5, 1.85, 1.52, 0],
        [14, 0, 0, 4.3, 1.8, 1.48, 0],
        [60, 0, 0, 2.5, 1.2, 1.1, 0],
    ], dtype=float)
    counts = np.array([30, 900, 950, 880, 5])
    size = track_size(boxes, counts)
    assert np.allclose(size, [4.4, 1.8, 1.5])
    # without counts the nearest frames decide
    assert np.allclose(track_size(boxes), [4.4, 1.8, 1.5])
    assert list(best_seen_order(counts, np.hypot(boxes[:, 0], boxes[:, 1]))[:3]) == [2, 1, 3]
    # a count within 10 % of the best ranks by range
    assert list(best_seen_order([100, 95], [20.0, 5.0])) == [1, 0]
    with pytest.raises(InputError):
        track_size(np.zeros((0, 7)))


def test_apply_track_size_keeps_the_bottom_on_the_ground():
    boxes = np.array([[10, 1, -0.9, 3.9, 1.7, 1.4, 0.2], [11, 1, -0.8, 4.2, 1.8, 1.6, 0.25]])
    out = apply_track_size(boxes, [4.4, 1.8, 1.5])
    assert np.allclose(out[:, 3:6], [4.4, 1.8, 1.5])
    assert np.allclose(out[:, 2] - out[:, 5] / 2, boxes[:, 2] - boxes[:, 5] / 2)
    assert np.allclose(out[:, [0, 1, 6]], boxes[:, [0, 1, 6]])
    centre = apply_track_size(boxes, [4.4, 1.8, 1.5], anchor="centre")
    assert np.allclose(centre[:, 2], boxes[:, 2])
    with pytest.raises(InputError):
        apply_track_size(boxes, [4.4, -1, 1.5])
    with pytest.raises(InputError):
        apply_track_size(boxes, [1, 2])


def test_box_point_counts(straight_scene):
    f = straight_scene.frames[0]
    counts = box_point_counts(f.points, f.labels.boxes)
    assert counts.shape == (1,) and counts[0] == points_in_box(f.points[:, :3], f.labels.boxes[0]).sum()


# --- real data ----------------------------------------------------------------------------------


def test_kitti_carry_to_the_end_both_ways(kitti_tracking_dir):
    """KITTI tracking 0000, all tracks of one end frame carried to the other end: the van stays
    on its points both ways; carried backward, the far van (labelled from frame 5 on) stops."""
    from sane.bench.tracking import _frame_time, _SceneData
    from sane.io import load_dataset

    scene = next(s for s in load_dataset(kitti_tracking_dir) if s.scene_id == "0000")
    data = _SceneData(scene, 20)
    last = len(data.frames) - 1
    for t0, order in ((0, range(1, last + 1)), (last, range(last - 1, -1, -1))):
        ids = sorted(data.tracks[t0])
        start = np.array([data.tracks[t0][i][0] for i in ids])
        frames = ({"points": data.frames[k].points, "pose": data.frames[k].pose,
                   "time": _frame_time(data.frames[k])} for k in order)
        f = data.frames[t0]
        res = carry_to_end(start, frames, pose_start=f.pose, time_start=_frame_time(f))
        assert set(res.reasons) <= set(STOP_REASONS)
        van = ids.index(0)
        assert res.reasons[van] == "end" and res.carried[van] == last
        ious = [bev_iou(b, data.tracks[k][0][0]) for b, k in zip(res.track_boxes(van), order)]
        assert min(ious) >= 0.85, np.round(ious, 3)
        if t0 == last:
            far = ids.index(3)
            assert res.reasons[far] in ("left", "unsure") and res.carried[far] <= 7
