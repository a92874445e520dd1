"""scripts/retrain_real.py: the real-data retraining run's steps, judged as the platform's job judges."""

from __future__ import annotations

import json

import pytest
import torch

from sane.segmentation.modelfile import save_model
from sane.segmentation.network import RangeUNet
from tests.scripts import load_script


def _model(path, data_dirs, seed):
    torch.manual_seed(seed)
    save_model(path, RangeUNet(widths=(4, 8, 8, 8)), cols=256, loss="denoise", params={},
               meta={"id": f"m{seed}", "data": [str(d) for d in data_dirs], "real_frames": 3, "seed": seed})
    return str(path)


def _scores(oneclick, ap):
    return {"geometric": {"oneclick_recall_50": 0.9, "oneclick_mean_iou": 0.7, "proposal_ap": 0.1},
            "learned": {"oneclick_recall_50": oneclick, "oneclick_mean_iou": 0.6, "proposal_ap": ap},
            "hybrid": {"oneclick_recall_50": oneclick, "oneclick_mean_iou": 0.6, "proposal_ap": ap}}


def test_after_models_that_rank_proposals_better_are_promoted(tmp_path, monkeypatch, capsys):
    script = load_script("retrain_real")
    held, train = tmp_path / "held", tmp_path / "train"
    held.mkdir(), train.mkdir()
    before = [_model(tmp_path / f"b{s}.pt", [train], s) for s in (0, 1)]
    after = [_model(tmp_path / f"a{s}.pt", [train], s + 10) for s in (0, 1)]
    fake = {before[0]: _scores(0.5, 0.50), before[1]: _scores(0.5, 0.52),
            after[0]: _scores(0.6, 0.80), after[1]: _scores(0.6, 0.83)}
    monkeypatch.setattr(script, "_frames", lambda dirs: ["frame"] * 4)
    monkeypatch.setattr(script, "score_model", lambda frames, path: fake[path])
    assert script.main(["--before", *before, "--after", *after, "--data", str(held)]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["step"] for r in lines] == ["score"] * 4 + ["before vs geometric", "after vs before"]
    assert lines[0]["trained_on"]["data"] == [str(train)] and lines[0]["frames"] == 4
    first, second = lines[4], lines[5]
    assert first["decision"]["promote"] and first["deployed"][0]["oneclick_segmenter"] == "geometric"
    assert second["current"]["proposal_ap"] == pytest.approx(0.51)
    assert second["decision"]["promote"] and second["decision"]["margins"]["proposal_ap"] == pytest.approx(0.305)


def test_a_model_trained_on_the_held_back_frames_is_refused(tmp_path):
    script = load_script("retrain_real")
    held = tmp_path / "held"
    held.mkdir()
    model = _model(tmp_path / "m.pt", [held], 0)
    with pytest.raises(SystemExit, match="trained on"):
        script._trained_on(model, [str(held)])
