"""Held-back scoring: the benchmarks' figures on labelled frames, each frame segmented once."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.bench.heldback import score_model, score_segmenter
from sane.errors import InputError
from sane.segmentation import BACKGROUND, SegmentationResult
from sane.segmentation.geometric import GeometricSegmenter
from sane.segmentation.targets import point_targets
from tests.engine.test_segmentation import tiny_model

KEYS = {"frames", "objects", "oneclick_recall_50", "oneclick_mean_iou", "proposal_ap", "fg_iou", "class_iou",
        "per_class"}


@pytest.fixture(scope="module")
def frames():
    from sane.synthetic import SyntheticConfig, make_scene

    return make_scene(SyntheticConfig(seed=11, n_frames=1, horizontal_resolution=0.4)).frames


class Oracle:
    """Each point's class from the reference boxes, counting its calls (a perfect segmenter)."""

    name = "oracle"
    version = "oracle-1"

    def __init__(self, frame):
        self.frame, self.calls = frame, 0

    def segment(self, points):
        self.calls += 1
        lab = self.frame.labels
        t = point_targets(points, lab.boxes, lab.classes, None)
        return SegmentationResult(np.where(t > 0, t, BACKGROUND).astype(np.int8),
                                  np.ones(len(points), np.float32), None, {})


class Counting(GeometricSegmenter):
    calls = 0

    def segment(self, points):
        Counting.calls += 1
        return super().segment(points)


def test_keys_and_a_perfect_segmenter(frames):
    oracle = Oracle(frames[0])
    out = score_segmenter(frames, oracle, scorer=oracle)
    assert KEYS <= set(out) and out["frames"] == 1 and out["objects"] > 5
    assert out["fg_iou"] == pytest.approx(1.0)
    assert all(out["class_iou"][c] == pytest.approx(1.0) for c in ("vehicle", "pedestrian"))
    assert set(out["class_iou"]) == {"vehicle", "pedestrian", "cyclist"}
    assert out["per_class"]["Car"]["objects"] > 0
    assert set(out["per_class"]["Car"]) == {"objects", "recall_50", "mean_iou"}
    assert sum(r["objects"] for c, r in out["per_class"].items() if c != "vehicle") == out["objects"]
    assert oracle.calls == 1  # one-click, proposals and the point-wise scores share one segmentation
    assert json.loads(json.dumps(out)) == out
    geo = score_segmenter(frames, "geometric")
    assert geo["class_iou"] is None and 0.0 < geo["fg_iou"] < 1.0
    assert out["proposal_ap"] >= geo["proposal_ap"]  # a perfect scorer ranks true proposals first
    assert frames[0].points.shape[0] > 0  # the caller's frame still loads its points


def test_each_frame_is_segmented_once(frames):
    Counting.calls = 0
    out = score_segmenter(frames, Counting())
    # once for all its scores; the proposals come from the stock geometric segmenter, not this one
    assert Counting.calls == len(frames) and out["segmenter"] == "geometric"


def test_score_model_scores_the_three_ways(frames, tmp_path, monkeypatch):
    from sane.segmentation.learned import LearnedSegmenter

    calls = {"learned": 0, "geometric": 0}
    learned_segment, geo_segment = LearnedSegmenter.segment, GeometricSegmenter.segment

    def count(name, fn):
        def wrapped(self, points):
            calls[name] += 1
            return fn(self, points)
        return wrapped

    monkeypatch.setattr(LearnedSegmenter, "segment", count("learned", learned_segment))
    monkeypatch.setattr(GeometricSegmenter, "segment", count("geometric", geo_segment))
    out = score_model(frames, tiny_model(tmp_path / "m.pt"))
    assert list(out) == ["geometric", "learned", "hybrid"]
    for scores in out.values():
        assert KEYS <= set(scores)
    assert calls == {"learned": len(frames), "geometric": len(frames)}
    assert out["geometric"]["class_iou"] is None and out["geometric"]["scorer"] is None
    assert out["learned"]["scorer"] == out["hybrid"]["scorer"] == out["learned"]["version"]
    assert out["learned"]["proposal_ap"] == out["hybrid"]["proposal_ap"]  # both ranked by the model
    # an untrained model is sure of nothing: the hybrid one-click is the geometric one
    assert out["hybrid"]["oneclick_recall_50"] == out["geometric"]["oneclick_recall_50"]


def test_no_frames_is_refused():
    with pytest.raises(InputError, match="no held-back frames"):
        score_segmenter([], "geometric")
