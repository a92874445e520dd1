"""The promotion rule: better than the run-to-run spread on some key, worse on none."""

from __future__ import annotations

import json

import pytest

from sane.errors import InputError
from sane.segmentation.promotion import KEYS, best_seed, choose_oneclick, decide, deployed_scores, run_spread


def s(recall, ap, iou=0.7):
    return {"oneclick_recall_50": recall, "proposal_ap": ap, "oneclick_mean_iou": iou}


def test_run_spread_is_the_sample_std():
    assert run_spread([s(0.5, 0.3)]) == {k: 0.0 for k in KEYS}
    sp = run_spread([s(0.5, 0.30), s(0.7, 0.30)])
    assert sp["oneclick_recall_50"] == pytest.approx(0.1414213, abs=1e-6)
    assert sp["proposal_ap"] == 0.0
    with pytest.raises(InputError):
        run_spread([])


def test_clearly_better_is_promoted():
    d = decide(s(0.60, 0.30), [s(0.70, 0.40), s(0.72, 0.42)])
    assert d.promote
    assert d.margins["oneclick_recall_50"] == pytest.approx(0.11)
    assert d.spread["proposal_ap"] == pytest.approx(max(0.0141421, 0.01), abs=1e-6)
    assert any("promoted" in r for r in d.reasons)
    out = d.to_dict()
    assert json.loads(json.dumps(out)) == out and out["promote"] is True


def test_within_the_spread_is_not_promoted():
    # the seeds disagree by more than the gain: not shown to be better
    d = decide(s(0.60, 0.30), [s(0.55, 0.30), s(0.75, 0.30)])
    assert not d.promote and d.margins["oneclick_recall_50"] == pytest.approx(0.05)
    assert d.spread["oneclick_recall_50"] > 0.05
    # a gain below min_margin does not count either
    assert not decide(s(0.60, 0.30), [s(0.605, 0.305)]).promote


def test_worse_on_one_key_blocks_promotion():
    d = decide(s(0.60, 0.30), [s(0.80, 0.20), s(0.80, 0.20)])
    assert not d.promote
    assert any("worse on proposal_ap" in r for r in d.reasons)


def test_the_current_models_spread_counts():
    cand = [s(0.65, 0.30), s(0.65, 0.30)]
    assert decide(s(0.60, 0.30), cand).promote
    d = decide(s(0.60, 0.30), cand, current_spread={"oneclick_recall_50": 0.08})
    assert not d.promote and d.spread["oneclick_recall_50"] == 0.08


def test_missing_scores_are_refused():
    with pytest.raises(InputError, match="proposal_ap"):
        decide({"oneclick_recall_50": 0.5}, [s(0.6, 0.3)])
    with pytest.raises(InputError):
        decide(s(0.5, 0.3), [])


def test_best_seed():
    assert best_seed([s(0.6, 0.3), s(0.7, 0.3), s(0.7, 0.3)]) == 1


def test_choose_oneclick_keeps_geometric_unless_clearly_beaten():
    scores = {"geometric": s(0.80, 0.2, 0.70), "learned": s(0.82, 0.4, 0.75), "hybrid": s(0.83, 0.4, 0.72)}
    assert choose_oneclick(scores, spread=0.05) == "geometric"
    assert choose_oneclick(scores, spread=0.01) == "hybrid"
    tie = dict(scores, learned=s(0.83, 0.4, 0.75))
    assert choose_oneclick(tie, spread=0.01) == "learned"  # equal recall: mean IoU decides
    assert choose_oneclick({"geometric": s(0.8, 0.2)}, spread=0.0) == "geometric"
    with pytest.raises(InputError):
        choose_oneclick({"learned": s(0.9, 0.2)}, spread=0.0)


def test_deployed_scores_take_the_chosen_oneclick_and_the_models_proposals():
    scores = {"geometric": s(0.80, 0.2), "learned": s(0.50, 0.4), "hybrid": s(0.81, 0.4)}
    out = deployed_scores(scores, spread=0.02)
    assert out == {"oneclick_recall_50": 0.80, "proposal_ap": 0.4, "oneclick_segmenter": "geometric"}


def _by_name(geo, learned, hybrid, ap):
    return {"geometric": {"oneclick_recall_50": geo, "oneclick_mean_iou": 0.7, "proposal_ap": 0.1},
            "learned": {"oneclick_recall_50": learned, "oneclick_mean_iou": 0.7, "proposal_ap": ap},
            "hybrid": {"oneclick_recall_50": hybrid, "oneclick_mean_iou": 0.7, "proposal_ap": ap}}


def test_judge_deploys_each_seed_with_its_one_click_and_compares_the_mean():
    from sane.segmentation.promotion import judge

    seeds = [_by_name(0.80, 0.60, 0.95, 0.70), _by_name(0.80, 0.62, 0.93, 0.74)]
    verdict = judge({"oneclick_recall_50": 0.80, "proposal_ap": 0.40}, seeds)
    assert [d["oneclick_segmenter"] for d in verdict.deployed] == ["hybrid", "hybrid"]
    assert verdict.decision.promote and verdict.best == 1  # 0.93 + 0.74 beats 0.95 + 0.70
    assert verdict.oneclick_spread >= 0.01
    assert verdict.to_dict()["decision"]["promote"] is True
    # a one-click gain inside the seeds' spread keeps geometric, and then only the AP decides
    noisy = [_by_name(0.80, 0.60, 0.70, 0.30), _by_name(0.80, 0.62, 0.88, 0.31)]
    verdict = judge({"oneclick_recall_50": 0.80, "proposal_ap": 0.40}, noisy)
    assert [d["oneclick_segmenter"] for d in verdict.deployed] == ["geometric", "geometric"]
    assert not verdict.decision.promote
