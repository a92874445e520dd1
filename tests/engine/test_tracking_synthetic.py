"""Guided tracking on ray-cast synthetic sequences (sane.synthetic), at a reduced resolution."""

from __future__ import annotations

import numpy as np
import pytest

from sane.iou import bev_iou, boxes_overlap
from sane.synthetic import scene_with_objects
from sane.tracking import Observation, TrackingParams, track_next_frame

FAST = dict(horizontal_resolution=0.4)  # ~35k points a frame instead of ~85k: fast enough


def _chain(scene, params, method="guided", locked_ids=()):
    """Track frame 0's reference boxes through the scene with no correction.

    Returns per frame k >= 1 the (ids, boxes) proposed, in the order of frame 0's track ids.
    """
    f0 = scene.frames[0]
    ids = list(f0.labels.track_ids)
    prev = f0.labels.boxes.copy()
    hist = [[] for _ in ids]
    out = []
    frame_prev = f0
    for k in range(1, len(scene.frames)):
        f = scene.frames[k]
        ref = dict(zip(f.labels.track_ids, f.labels.boxes))
        locked = np.array([i in locked_ids for i in ids])
        for j, i in enumerate(ids):
            if locked[j]:
                prev[j] = ref[i]  # the annotator finalised this box in frame k
        pred = track_next_frame(
            prev, hist, f.points, frame_prev.pose, f.pose, params, locked=locked,
            method=method, time_prev=frame_prev.timestamp, time_next=f.timestamp,
            prev_std=None if k == 1 else params.proposal_std,
        )
        for j, tr in enumerate(hist):
            std = None if k == 1 else params.proposal_std
            tr.append(Observation(prev[j], frame_prev.timestamp, frame_prev.pose, std))
        out.append((ids, pred, ref))
        prev, frame_prev = pred.copy(), f
    return out


@pytest.fixture(scope="module")
def turning_ego_scene():
    # full KITTI-like resolution here (one car: still well under a second to ray-cast); at
    # coarser resolutions the fit loses centimetres to the few returns on the car's faces
    return scene_with_objects(
        [{"cls": "Car", "box": [15, -3.5, 0, 4.4, 1.8, 1.5, 0], "velocity": (8.0, 0.0)}],
        n_frames=11, ego_speed=6.0, ego_yaw_rate=0.3,
    )


def test_constant_speed_car_seen_from_turning_ego(turning_ego_scene):
    """Chained over 10 frames from one reference box: every proposal keeps IoU >= 0.9."""
    scene = turning_ego_scene
    assert scene.has_poses
    chain = _chain(scene, TrackingParams())
    assert len(chain) == 10
    ious = [bev_iou(pred[0], ref[ids[0]]) for ids, pred, ref in chain]
    assert min(ious) >= 0.9, np.round(ious, 3)


def test_without_the_search_the_same_car_is_lost(turning_ego_scene):
    """The motion model alone, started from one box, cannot know the car's speed."""
    chain = _chain(turning_ego_scene, TrackingParams(), method="motion")
    ids, pred, ref = chain[-1]
    assert bev_iou(pred[0], ref[ids[0]]) < 0.5


@pytest.fixture(scope="module")
def passing_scene():
    # two cars in neighbouring lanes, 0.1 m apart sideways, passing each other at 7 m/s each
    return scene_with_objects(
        [
            {"cls": "Car", "box": [9, -0.95, 0, 4.4, 1.8, 1.5, 0], "velocity": (7.0, 0.0)},
            {"cls": "Car", "box": [24, 0.95, 0, 4.4, 1.8, 1.5, np.pi], "velocity": (-7.0, 0.0)},
        ],
        n_frames=16, ego_speed=2.0, **FAST,
    )


def test_cars_passing_close_never_overlap(passing_scene):
    params = TrackingParams(padding=1.5)  # a wide window makes the neighbour tempting
    chain = _chain(passing_scene, params)
    gaps = []
    for ids, pred, ref in chain:
        assert not boxes_overlap(pred).any()
        gaps.append(abs(pred[0, 0] - pred[1, 0]))
        for j, i in enumerate(ids):
            if i in ref:
                assert bev_iou(pred[j], ref[i]) > 0.5
    assert min(gaps) < 1.0  # they really did pass each other
    # the case is a real one: with overlaps ignored, the search alone pushes them together
    blind = _chain(passing_scene, params.replace(overlap_area=np.inf))
    assert any(boxes_overlap(pred).any() for _, pred, _ in blind)


def test_cars_passing_close_one_step_from_references(passing_scene):
    """Each frame from the reference history (the benchmark's 1-step protocol): no overlaps."""
    frames = passing_scene.frames
    params = TrackingParams(padding=1.5)
    for k in range(len(frames) - 1):
        f, g = frames[k], frames[k + 1]
        hist = [
            [Observation(frames[j].labels.boxes[n], frames[j].timestamp, frames[j].pose)
             for j in range(k)]
            for n in range(len(f.labels))
        ]
        pred = track_next_frame(f.labels.boxes, hist, g.points, f.pose, g.pose, params,
                                time_prev=f.timestamp, time_next=g.timestamp)
        assert not boxes_overlap(pred).any()


def test_locked_box_stays_exactly_where_it_was(passing_scene):
    chain = _chain(passing_scene, TrackingParams(padding=1.5), locked_ids=(1,))
    for ids, pred, ref in chain:
        np.testing.assert_array_equal(pred[1], ref[ids[1]])  # bit for bit the finalised box
        assert not boxes_overlap(pred).any()


def test_parked_cars_bumper_to_bumper_with_a_locked_neighbour():
    scene = scene_with_objects(
        [{"cls": "Car", "box": [12, 3, 0, 4.0, 1.8, 1.5, 0]},
         {"cls": "Car", "box": [16.5, 3, 0, 4.0, 1.8, 1.5, 0]}],
        n_frames=2, ego_speed=5.0, **FAST,
    )
    f0, f1 = scene.frames
    prev = f0.labels.boxes.copy()
    # the annotator already finalised car 1 in frame 1, a little too far back: it must stay so
    final = scene.frames[1].labels.boxes[1].copy()
    final[0] -= 0.3
    prev[1] = final
    pred = track_next_frame(prev, None, f1.points, f0.pose, f1.pose, TrackingParams(),
                            locked=[1], time_prev=f0.timestamp, time_next=f1.timestamp)
    np.testing.assert_array_equal(pred[1], final)
    assert not boxes_overlap(pred).any()
    assert bev_iou(pred[0], f1.labels.boxes[0]) > 0.7
