"""The segmentation benchmark: its keys, its scores on a hand-checkable case, its CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.bench.segmentation import evaluate_segmenters, foreground_scores
from sane.segmentation import BACKGROUND, UNKNOWN_FOREGROUND, VEHICLE, SegmentationResult
from sane.segmentation.targets import IGNORE


def test_foreground_scores_count_only_targeted_points():
    t = np.array([VEHICLE, VEHICLE, BACKGROUND, BACKGROUND, IGNORE])
    p = np.array([VEHICLE, BACKGROUND, UNKNOWN_FOREGROUND, BACKGROUND, VEHICLE], dtype=np.int8)
    s = foreground_scores(p, t)
    assert (s["tp"], s["fp"], s["fn"]) == (1, 1, 1)
    assert s[f"c{VEHICLE}"] == (1, 2)


class Oracle:
    """Foreground exactly inside the reference boxes (a perfect segmenter for the test)."""

    name = "oracle"
    version = "1"

    def __init__(self, frame):
        self.frame = frame

    def segment(self, points):
        from sane.segmentation.targets import point_targets

        lab = self.frame.labels
        t = point_targets(points, lab.boxes, lab.classes, None)
        ids = np.where(t > 0, t, BACKGROUND).astype(np.int8)
        return SegmentationResult(ids, np.ones(len(points), np.float32), None, {})


@pytest.fixture(scope="module")
def scene():
    from sane.synthetic import SyntheticConfig, make_scene

    return make_scene(SyntheticConfig(seed=11, n_frames=1, horizontal_resolution=0.3))


def test_evaluate_segmenters_keys_and_oracle(scene):
    from sane.segmentation import get_segmenter

    frame = scene.frames[0]
    out = evaluate_segmenters([scene], {"geometric": get_segmenter("geometric"), "oracle": Oracle(frame)})
    assert out["frames"] == 1
    for name in ("geometric", "oracle"):
        e = out["segmenters"][name]
        for k in ("fg_iou", "oneclick_mean_iou", "oneclick_recall_50", "ms_per_frame"):
            assert k in e
        assert 0.0 <= e["fg_iou"] <= 1.0 and 0.0 <= e["oneclick_recall_50"] <= 1.0
    assert out["segmenters"]["oracle"]["fg_iou"] == pytest.approx(1.0)
    assert out["best_oneclick"] in ("geometric", "oracle")


def test_cli_on_real_kitti(kitti_object_dir, tmp_path, capsys):
    from sane.bench.__main__ import main

    path = tmp_path / "seg.json"
    rc = main(["segmentation", "--data", str(kitti_object_dir), "--segmenters", "geometric",
               "--json", str(path)])
    assert rc == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    out = json.loads(last)
    assert out == json.loads(path.read_text())
    assert out["frames"] == 10
    g = out["segmenters"]["geometric"]
    assert 0.0 < g["fg_iou"] < 1.0 and g["oneclick_recall_50"] > 0.0
