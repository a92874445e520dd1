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


def test_one_object_one_proposal():
    frame = _street().frames[0]
    boxes = propose_frame(frame.points).boxes
    iou = bev_iou_matrix(boxes, boxes)
    np.fill_diagonal(iou, 0.0)
    assert iou.max() <= 0.5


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


# --- scoring proposals with a learned segmenter ------------------------------------------------------

class OracleScorer:
    """Calls exactly the points inside the labelled boxes objects (a perfect learned segmenter)."""

    name, version = "oracle", "1"

    def __init__(self, boxes):
        self.boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)

    def segment(self, points):
        from sane.boxes import points_in_boxes
        from sane.segmentation import BACKGROUND, VEHICLE, SegmentationResult

        inside = points_in_boxes(points[:, :3], self.boxes).any(axis=1)
        ids = np.where(inside, VEHICLE, BACKGROUND).astype(np.int8)
        return SegmentationResult(ids, np.ones(len(points), dtype=np.float32))


def _street():
    """A car, a pedestrian, and a wall and a bush that the geometric segmenter calls foreground."""
    return scene_with_objects([
        {"cls": "Car", "box": [10.0, 3.0, 4.2, 1.8, 1.5, 0.3]},
        {"cls": "Pedestrian", "box": [8.0, -3.0, 0.6, 0.6, 1.75, 0.0]},
        {"cls": "Wall", "box": [16.0, -6.0, 3.5, 0.3, 1.6, 0.0]},
        {"cls": "Bush", "box": [13.0, 7.0, 1.6, 1.4, 1.2, 0.0]},
    ])


def test_objectness_is_the_share_of_points_called_objects():
    from sane.proposals import objectness
    from sane.segmentation import BACKGROUND, PEDESTRIAN, VEHICLE, SegmentationResult

    ids = np.array([VEHICLE, VEHICLE, BACKGROUND, PEDESTRIAN, BACKGROUND], dtype=np.int8)
    res = SegmentationResult(ids, np.ones(5, dtype=np.float32))
    assert objectness(res, np.array([0, 1, 2, 3])) == 0.75
    assert objectness(res, np.array([2, 4])) == 0.0
    assert objectness(res, np.array([], dtype=np.int64)) == 0.0


def test_a_scorer_scores_each_proposal_by_its_points():
    from sane.proposals import objectness

    frame = _street().frames[0]
    scorer = OracleScorer(frame.labels.boxes)
    plain = propose_frame(frame.points)
    scored = propose_frame(frame.points, scorer=scorer)
    np.testing.assert_allclose(scored.boxes, plain.boxes)  # scoring never changes the boxes
    assert scored.scorer_name == "oracle-1" and plain.scorer_name == ""
    assert [len(m) for m in scored.members] == list(scored.point_counts)
    expected = [objectness(scorer.segment(frame.points), m) for m in scored.members]
    np.testing.assert_allclose(scored.scores, expected)
    iou = bev_iou_matrix(scored.boxes, frame.labels.boxes).max(axis=1)
    assert np.all(scored.scores[iou > 0.5] > 0.6)  # the car and the pedestrian
    assert np.all(scored.scores[iou == 0] < 0.2)  # the wall and the bush, if proposed
    assert (iou == 0).any()  # the geometric segmenter did propose at least one of them


def test_a_filled_gap_scores_the_lower_of_its_ends():
    car = np.array([10.0, 0, 0, 4, 2, 1.5, 0.0])
    frames = [np.array([car + [t, 0, 0, 0, 0, 0, 0]]) if t != 1 else np.zeros((0, 7)) for t in range(3)]
    classes = [["Car"], [], ["Car"]]
    linked = link_tracks(frames, classes, scores_per_frame=[np.array([0.9]), np.array([]), np.array([0.4])])
    (_, _, _, score), = linked.filled[1]
    assert score == 0.4
    (_, _, _, default), = link_tracks(frames, classes).filled[1]
    assert default == 0.5


def test_proposals_benchmark_ranks_by_the_scorer():
    from sane.bench.proposals import average_precision, evaluate_proposals

    scene = _street()
    result = evaluate_proposals([scene], {"none": None, "oracle": OracleScorer(scene.frames[0].labels.boxes)},
                                min_score=0.5, min_points=15)
    assert result["frames"] == 1 and result["true_proposals"] == 2
    oracle, none = result["scorers"]["oracle"], result["scorers"]["none"]
    assert oracle["ap"] == 1.0 and oracle["precision"] == 1.0 and oracle["true_kept"] == 1.0
    assert oracle["object_recall_50"] == result["object_recall_50_ceiling"] == 1.0
    assert none["shown_per_frame"] > oracle["shown_per_frame"] == 2
    assert result["best_ap"] == "oracle"
    # average precision by hand: ranked T F T -> (1/1 + 2/3) / 2
    assert average_precision(np.array([0.9, 0.8, 0.7]), np.array([True, False, True])) == (1 + 2 / 3) / 2
    assert average_precision(np.array([0.1]), np.array([False])) == 0.0


def test_naming_the_proposer_version_never_imports_torch():
    """The web process keys a precompute by this version; it must not load the network to do so."""
    import subprocess
    import sys

    code = ("import sys; from sane.proposals import proposer_version; "
            "v = proposer_version('ce'); assert '+ce-' in v, v; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
