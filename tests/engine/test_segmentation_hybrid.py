"""The hybrid segmenter: learned classes where the model is sure, geometric foreground elsewhere."""

from __future__ import annotations

import numpy as np
import pytest

from sane.errors import InputError
from sane.segmentation import BACKGROUND, PEDESTRIAN, UNKNOWN_FOREGROUND, VEHICLE, SegmentationResult, get_segmenter
from sane.segmentation.hybrid import HybridSegmenter
from tests.engine.test_segmentation import tiny_model


class Fixed:
    """A segmenter that answers the given classes and confidences whatever the points."""

    def __init__(self, name, ids, conf, ground=None):
        self.name, self.version = name, f"{name}-7"
        self.ids, self.conf, self.ground = np.asarray(ids, np.int8), np.asarray(conf, np.float32), ground

    def segment(self, points):
        return SegmentationResult(self.ids.copy(), self.conf.copy(), self.ground, {})


# point:        0 sure car   1 unsure car  2 sure bg      3 unsure bg   4 far sure bg  5 far sure ped  6 far, no geo
XY = np.array([[10, 0], [10, 1], [12, 0], [12, 1], [40, 0], [45, 2], [50, 0]], np.float32)
POINTS = np.c_[XY, np.zeros((len(XY), 2), np.float32)]
LEARNED = Fixed("learned", [VEHICLE, VEHICLE, BACKGROUND, BACKGROUND, BACKGROUND, PEDESTRIAN, BACKGROUND],
                [0.95, 0.60, 0.90, 0.55, 0.90, 0.90, 0.90])
GEOMETRIC = Fixed("geometric", [BACKGROUND, UNKNOWN_FOREGROUND, UNKNOWN_FOREGROUND, UNKNOWN_FOREGROUND,
                                UNKNOWN_FOREGROUND, UNKNOWN_FOREGROUND, BACKGROUND],
                  [0.7] * 7, ground="the ground")


def test_learned_where_sure_geometric_where_unsure_or_far():
    res = HybridSegmenter(LEARNED, GEOMETRIC, confident=0.8, far=30.0).segment(POINTS)
    assert res.class_ids.tolist() == [
        VEHICLE,  # sure: the learned class, even where the geometric segmenter saw ground
        UNKNOWN_FOREGROUND,  # unsure: the geometric foreground, without a class
        BACKGROUND,  # sure background near by: the wall the geometric segmenter took for an object
        UNKNOWN_FOREGROUND,  # unsure background: the geometric foreground counts
        UNKNOWN_FOREGROUND,  # far: the geometric foreground counts whatever the model says
        PEDESTRIAN,  # far but a sure object: its class stays
        BACKGROUND,  # far and no geometric foreground
    ]
    assert res.confidence.tolist() == pytest.approx([0.95, 0.7, 0.90, 0.7, 0.7, 0.90, 0.7])
    assert res.ground == "the ground" and res.class_ids.dtype == np.int8
    assert res.info["segmenter"] == "hybrid"


def test_thresholds_move_the_boundary():
    all_learned = HybridSegmenter(LEARNED, GEOMETRIC, confident=0.0, far=100.0).segment(POINTS)
    assert all_learned.class_ids.tolist() == LEARNED.ids.tolist()
    all_geometric = HybridSegmenter(LEARNED, GEOMETRIC, confident=1.0).segment(POINTS)
    assert all_geometric.class_ids.tolist() == GEOMETRIC.ids.tolist()


def test_version_names_both_parts_and_bad_settings_are_refused():
    seg = HybridSegmenter(LEARNED, GEOMETRIC)
    assert seg.name == "hybrid"
    assert "learned-7" in seg.version and "geometric-7" in seg.version
    assert HybridSegmenter(LEARNED, GEOMETRIC, confident=0.5).version != seg.version
    with pytest.raises(InputError):
        HybridSegmenter(LEARNED, GEOMETRIC, confident=1.5)
    with pytest.raises(InputError):
        HybridSegmenter(LEARNED, GEOMETRIC, far=0)
    with pytest.raises(InputError):
        seg.segment(np.zeros((3, 2)))


def test_registered_with_a_model_file(tmp_path):
    from sane.synthetic import SyntheticConfig, make_scene

    frame = make_scene(SyntheticConfig(seed=5, n_frames=1, horizontal_resolution=0.5)).frames[0]
    path = tiny_model(tmp_path / "m.pt")
    seg = get_segmenter("hybrid", model=path, loss="denoise")
    assert seg.name == "hybrid" and seg.learned.path == str(path) and "geometric" in seg.version
    p = frame.points
    res = seg.segment(p)
    assert res.class_ids.shape == (p.shape[0],) and res.confidence.shape == (p.shape[0],)
    # an untrained model is sure of nothing: everything is the geometric segmenter's call
    geo = get_segmenter("geometric").segment(p)
    sure = seg.learned.segment(p).confidence >= 0.8
    assert np.array_equal(res.foreground[~sure], geo.foreground[~sure])
    loose = get_segmenter("hybrid", model=path, fg_threshold=1.0, confident=0.0, far=1e9).segment(p)
    assert np.all(loose.foreground)  # the learned part's own settings pass through
    with pytest.raises(InputError):
        get_segmenter("hybrid", model=path, loss="geometric")
