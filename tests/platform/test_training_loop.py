"""The loop: accepted labels train a segmenter, the held-back frames judge it, the winner is promoted.

A tiny network (``TINY``) trained 40 steps on the three accepted frames of a synthetic project ranks
the held-back gold frame's proposals better than their geometric confidence does, by more than the
spread of its two seeds: it is promoted. A candidate that scores worse than what the project uses is
never promoted, whatever its weights happen to be: that test makes its held-back scores worse by
construction, so its outcome does not hang on how lucky one step of training was."""

from __future__ import annotations

import json

import pytest
from django.core.files.storage import default_storage
from django.core.management import call_command

from sane.segmentation import promotion
from sane.segmentation.modelfile import file_version
from tasks.actions.training import files, registry, runs
from tasks.models import SegmenterModel, TrainingRun
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_training_data import TINY, make_reviewed_project

pytestmark = pytest.mark.django_db


@pytest.fixture(autouse=True)
def starts_from_geometric(settings):
    """These projects start from the geometric segmenter alone (no shipped scorer): the baseline a
    first model must beat is then the geometric confidence (see test_training_baseline for the
    shipped scorer)."""
    settings.SANE_PROPOSAL_SCORER = "none"

# 40 steps at a high learning rate: enough for the tiny network to learn what foreground looks like
# whichever of the 4 frames is the held-back gold frame (at 20 steps only 2 of the 4 choices won).
# The gold frame is fixed (frame 0): left to the task it is drawn from database ids, which depend
# on the tests run before; and one torch thread keeps the runs bit-reproducible.
LEARNS = {**TINY, "steps": 40, "lr": 0.03, "seeds": [0, 1], "checkpoint_every": 10}


def test_a_segmenter_trained_on_accepted_labels_is_promoted(media_dir, django_capture_on_commit_callbacks,
                                                            one_torch_thread):
    project = make_reviewed_project(gold=0)
    with django_capture_on_commit_callbacks() as callbacks:
        run = runs.start_training(project, LEARNS)  # no broker: the job runs here
    run.refresh_from_db()
    assert run.status == TrainingRun.Status.DONE and run.progress == 1.0 and run.message.startswith("promoted")
    assert run.resumed == 0 and run.checkpoint_step == 40 and run.heartbeat_at and run.finished_at
    judged = run.result["judged"]
    assert judged["outcome"] == "promoted"
    models = {m.settings["seed"]: m for m in SegmenterModel.objects.filter(training_run=run)}
    assert sorted(models) == [0, 1]
    best = models[judged["best_seed"]]
    assert registry.active_model(project) == best and best.status == SegmenterModel.Status.PROMOTED
    assert all(m.status == SegmenterModel.Status.REJECTED for s, m in models.items() if s != judged["best_seed"])
    # the promoted model beats the starting one (geometric) on the held-back frame by more than the seeds' spread
    start = judged["current"]["scores"]
    spread = best.scores["spread"]
    mean_ap = sum(m.scores["deployed"]["proposal_ap"] for m in models.values()) / 2
    assert judged["current"]["name"] == "geometric"
    assert mean_ap - start["proposal_ap"] > spread["proposal_ap"]
    assert best.scores["deployed"]["proposal_ap"] > start["proposal_ap"]
    assert best.scores["deployed"]["oneclick_recall_50"] >= start["oneclick_recall_50"] - spread["oneclick_recall_50"]
    assert best.oneclick_segmenter == judged["oneclick_segmenter"] in ("geometric", "learned", "hybrid")
    assert set(best.scores["heldback"]) == {"geometric", "learned", "hybrid"}
    # what it was trained on: the accepted frames, never a held-back one
    data = run.result["data"]
    assert best.data["train"] == data["train"] and set(data["train"]).isdisjoint(data["heldback"])
    assert data["gold_frames"] == data["heldback_frames"] == 1
    # its file is in storage under its version; the run's checkpoints are gone
    assert best.file.name == f"models/{best.version}.pt"
    with default_storage.open(best.file.name, "rb") as fh:
        assert file_version(fh.read()) == best.version
    assert files.clear_checkpoints(run.pk) == 0
    # the switch is recorded, and precompute runs again after the commit for frames no worker started on
    assert [h["action"] for h in registry.history(best)] == ["activated"]
    assert registry.history(best)[0]["previous"] is None
    assert len(callbacks) >= 1
    # the job is keyed by the run: running it again returns the result and trains nothing
    again = runs.run_training(run.pk)
    assert again["judged"] == judged and SegmenterModel.objects.count() == 2


def _worse_than_geometric(score_model, by: float = 0.2):
    """``score_model`` whose candidate ("learned", "hybrid") scores fall ``by`` below the geometric
    segmenter's on every key: a loser by construction."""
    def scored(frames, model_path, **kw):
        out = score_model(frames, model_path, **kw)
        geo = out["geometric"]
        for name in ("learned", "hybrid"):
            out[name] = {**out[name], **{k: max(0.0, float(geo[k]) - by) for k in promotion.KEYS}}
        return out
    return scored


def test_a_forced_loser_is_not_promoted(media_dir, capsys, monkeypatch, one_torch_thread):
    """A trained candidate (one step, through the command) that scores below geometric on the held-back
    frame: nothing switches, and the run says why."""
    from tasks.actions.training import judging

    monkeypatch.setattr(judging, "score_model", _worse_than_geometric(judging.score_model))
    project = make_reviewed_project("loser", gold=0)
    capsys.readouterr()  # the import's own lines
    settings = {k: v for k, v in TINY.items() if k not in ("steps", "seeds", "synthetic")}
    call_command("train_segmenter", "--project", "loser", "--steps", "1", "--seeds", "0", "--synthetic", "1",
                 "--train-settings", json.dumps(settings), "--here")
    result = json.loads(capsys.readouterr().out)
    assert result["status"] == "done" and result["judged"]["outcome"] == "not promoted"
    assert result["judged"]["promoted"] is None and result["message"].startswith("not promoted")
    assert registry.active_model(project) is None
    [model] = SegmenterModel.objects.filter(project=project)
    assert model.status == SegmenterModel.Status.REJECTED and not model.active
    current = result["judged"]["current"]["scores"]
    assert model.settings["steps"] == 1 and model.scores["deployed"]["proposal_ap"] < current["proposal_ap"]
    assert model.scores["deployed"]["oneclick_recall_50"] <= current["oneclick_recall_50"]
