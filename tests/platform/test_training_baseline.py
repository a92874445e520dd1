"""With no active model, a candidate is judged against what the project really uses today: the
geometric one-click and the proposals ranked by the shipped scorer (SANE_PROPOSAL_SCORER)."""

from __future__ import annotations

import pytest

from sane.segmentation.base import default_model_path
from tasks.actions.training import judging

GEO = {"oneclick_recall_50": 0.8, "oneclick_mean_iou": 0.7, "proposal_ap": 0.3}


def test_no_active_model_and_no_scorer_means_geometric(settings):
    settings.SANE_PROPOSAL_SCORER = "none"
    name, scores, spread = judging.score_current([], None, {"geometric": GEO})
    assert name == "geometric" and scores["proposal_ap"] == 0.3 and scores["oneclick_recall_50"] == 0.8
    assert spread is None


@pytest.mark.parametrize("scorer", ["ce", "denoise"])
def test_no_active_model_is_judged_with_the_shipped_scorer(settings, monkeypatch, scorer):
    settings.SANE_PROPOSAL_SCORER = scorer
    seen = []

    def fake_score_model(frames, path):
        seen.append(path)
        return {"learned": {"proposal_ap": 0.9}}

    monkeypatch.setattr(judging, "score_model", fake_score_model)
    name, scores, _ = judging.score_current(["frame"], None, {"geometric": GEO})
    assert seen == [default_model_path(scorer)]
    assert name == f"geometric + shipped {scorer}"
    assert scores == {"oneclick_recall_50": 0.8, "proposal_ap": 0.9, "oneclick_segmenter": "geometric"}
