"""Automatic proposals: one box per object of a synthetic frame, and tracks across frames."""

from __future__ import annotations

import numpy as np

from sane.iou import bev_iou_matrix
from sane.proposals import foreground_clusters, link_tracks, propose_frame
from sane.synthetic import scene_with_objects


def test_clusters_split_by_radius():
    a = np.random.default_rng(0).normal([0, 0, 0], 0.2, (50, 3))
    b = np.random.default_rng(1).normal([5, 0, 0], 0.2, (30, 3))
    tiny = np.array([[20.0, 0, 0]])
    clusters = foreground_clusters(np.vstack([a, b, tiny]), radius=0.5, min_points=5)
    assert [len(c) for c in clusters] == [50, 30]
    assert set(clusters[1]) == set(range(50, 80))


def test_propose_frame_finds_the_cars():
    scene = scene_with_objects([
        {"cls": "Car", "box": [10.0, 3.0, 4.2, 1.8, 1.5, 0.3]},
        {"cls": "Car", "box": [14.0, -4.0, 4.5, 1.8, 1.5, -0.2]},
    ])
    frame = scene.frames[0]
    result = propose_frame(frame.points)
    assert result.class_ids.shape == (frame.points.shape[0],)
    assert len(result.boxes) >= 2
    iou = bev_iou_matrix(frame.labels.boxes, result.boxes)
    assert np.all(iou.max(axis=1) > 0.7)  # every car has a proposal that fits it


def test_link_tracks_keeps_ids_and_fills_gaps():
    car = np.array([10.0, 0, 0, 4, 2, 1.5, 0.0])
    ped = np.array([5.0, 5, 0, 0.6, 0.6, 1.7, 0.0])
    frames = []
    for t in range(5):
        boxes = [car + [t * 1.0, 0, 0, 0, 0, 0, 0]]
        if t != 2:  # the pedestrian is missed in frame 2
            boxes.append(ped + [0, t * 0.1, 0, 0, 0, 0, 0])
        frames.append(np.array(boxes))
    classes = [["Car", "Pedestrian"] if len(b) == 2 else ["Car"] for b in frames]
    linked = link_tracks(frames, classes)
    assert linked.n_tracks == 2
    car_ids = {int(ids[0]) for ids in linked.track_ids}
    ped_ids = {int(ids[1]) for ids in linked.track_ids if len(ids) == 2}
    assert len(car_ids) == 1 and len(ped_ids) == 1 and car_ids != ped_ids
    (key, box, cls, _), = linked.filled[2]
    assert key in ped_ids and cls == "Pedestrian"
    np.testing.assert_allclose(box[:2], [5.0, 5.2], atol=1e-9)


def test_link_tracks_with_poses_follows_world_positions():
    # a parked car seen from an ego that drives forward 1 m per frame: sensor-frame x shrinks
    poses = [np.eye(4) for _ in range(4)]
    for t, pose in enumerate(poses):
        pose[0, 3] = t * 1.0
    frames = [np.array([[20.0 - t, 0, 0, 4, 2, 1.5, 0]]) for t in range(4)]
    linked = link_tracks(frames, [["Car"]] * 4, poses=poses, gate=0.5)
    assert linked.n_tracks == 1
