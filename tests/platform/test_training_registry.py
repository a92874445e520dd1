"""The model registry: activate, pin, unpin and roll back, each recorded; a pinned model stays active
whatever a run scores, and a roll back walks the record back to geometric.

The models here are registry rows (no training); the held-back scores a run would compute are given,
so the promotion rule's consequences are checked on their own."""

from __future__ import annotations

import pytest

from tasks.actions.training import judging, registry
from tasks.models import Project, SegmenterModel, TrainingRun

pytestmark = pytest.mark.django_db


def _scores(recall: float, ap: float) -> dict:
    one = {"oneclick_recall_50": recall, "oneclick_mean_iou": 0.7, "proposal_ap": ap}
    return {"geometric": {"oneclick_recall_50": 0.8, "oneclick_mean_iou": 0.7, "proposal_ap": 0.5},
            "learned": one, "hybrid": dict(one, oneclick_recall_50=recall - 0.01)}


@pytest.fixture
def project():
    return Project.objects.create(name="registry")


def _model(project, name: str) -> SegmenterModel:
    return SegmenterModel.objects.create(project=project, version=name * 64, loss="denoise",
                                         file=f"models/{name * 64}.pt")


def test_activations_are_recorded_and_roll_back_walks_them_back(project, django_capture_on_commit_callbacks):
    a, b, c = (_model(project, n) for n in "abc")
    with django_capture_on_commit_callbacks() as callbacks:
        for m in (a, b, c):
            registry.activate(m, f"test {m.version[0]}")
    assert len(callbacks) == 3  # precompute runs again after each switch
    c.refresh_from_db()
    assert registry.active_model(project) == c
    assert [h["previous"] for h in registry.history(c)] == [b.pk]
    assert [h["action"] for h in registry.history(SegmenterModel.objects.get(pk=b.pk))] == ["activated",
                                                                                          "deactivated"]
    assert registry.roll_back(project) == b
    assert registry.roll_back(project) == a  # b took back its own place: the next roll back goes further
    assert registry.roll_back(project) is None  # a was activated over geometric
    assert registry.active_model(project) is None and registry.roll_back(project) is None
    assert SegmenterModel.objects.filter(project=project, active=True).count() == 0
    with django_capture_on_commit_callbacks() as callbacks:
        registry.activate(a, "again")
        registry.activate(a, "no change")
    assert len(callbacks) == 1  # activating the active model changes nothing


def test_pin_keeps_a_model_active_and_unpin_lets_runs_replace_it(project, monkeypatch):
    pinned, candidate, other = (_model(project, n) for n in "pqr")
    registry.pin(pinned)
    pinned.refresh_from_db()
    assert pinned.active and pinned.pinned and registry.history(pinned)[-1]["action"] == "pinned"
    # a run whose candidate clearly beats the pinned model: recorded, not switched
    monkeypatch.setattr(judging.files, "local_model_file", lambda model, folder: f"{folder}/{model.version}.pt")
    monkeypatch.setattr(judging, "score_model", lambda frames, path: _scores(0.8, 0.4))  # the current model's
    run = TrainingRun.objects.create(project=project, status=TrainingRun.Status.RUNNING)
    raw = {0: _scores(0.95, 0.9), 1: _scores(0.93, 0.88)}
    verdict = judging.judge(run, [], {0: candidate, 1: other}, raw, min_margin=0.01)
    assert verdict["decision"]["promote"] and verdict["outcome"] == "pinned" and verdict["promoted"] is None
    assert registry.active_model(project) == pinned
    candidate.refresh_from_db()
    other.refresh_from_db()
    assert candidate.status == SegmenterModel.Status.CANDIDATE and other.status == SegmenterModel.Status.REJECTED
    assert candidate.oneclick_segmenter == "learned"  # it beats geometric one-click by more than the spread
    assert candidate.scores["current"].startswith("denoise-pppp")
    # unpinned, the same scores promote the candidate
    registry.unpin(pinned)
    run.status = TrainingRun.Status.DONE
    run.save()
    run2 = TrainingRun.objects.create(project=project, status=TrainingRun.Status.RUNNING)
    verdict = judging.judge(run2, [], {0: candidate, 1: other}, raw, min_margin=0.01)
    assert verdict["outcome"] == "promoted" and verdict["promoted"] == candidate.version
    candidate.refresh_from_db()
    assert registry.active_model(project) == candidate and candidate.status == SegmenterModel.Status.PROMOTED
    assert registry.history(candidate)[-1]["previous"] == pinned.pk
    # the manager rolls back: the pinned model is back (unpinned), then geometric
    assert registry.roll_back(project) == pinned
    assert registry.roll_back(project) is None


def test_pinning_another_model_drops_the_first_pin(project):
    first, second = _model(project, "x"), _model(project, "y")
    registry.pin(first)
    registry.pin(second)
    first.refresh_from_db()
    second.refresh_from_db()
    assert second.active and second.pinned and not first.active and not first.pinned
    registry.unpin(second)
    second.refresh_from_db()
    assert second.active and not second.pinned  # it stays active until a run promotes another
    assert [h["action"] for h in registry.history(second)] == ["activated", "pinned", "unpinned"]


def test_a_candidate_no_better_than_the_current_model_is_rejected(project, monkeypatch):
    current, candidate = _model(project, "m"), _model(project, "n")
    registry.activate(current, "test")
    SegmenterModel.objects.filter(pk=current.pk).update(oneclick_segmenter="hybrid",
                                                        scores={"spread": {"proposal_ap": 0.05}})
    monkeypatch.setattr(judging.files, "local_model_file", lambda model, folder: f"{folder}/{model.version}.pt")
    monkeypatch.setattr(judging, "score_model", lambda frames, path: _scores(0.91, 0.8))
    run = TrainingRun.objects.create(project=project, status=TrainingRun.Status.RUNNING)
    verdict = judging.judge(run, [], {0: candidate}, {0: _scores(0.9, 0.84)}, min_margin=0.01)
    # +0.04 proposal AP is within the current model's own spread (0.05)
    assert not verdict["decision"]["promote"] and verdict["outcome"] == "not promoted"
    assert verdict["current"]["scores"]["oneclick_recall_50"] == pytest.approx(0.90)  # its hybrid one-click
    candidate.refresh_from_db()
    assert candidate.status == SegmenterModel.Status.REJECTED and registry.active_model(project).pk == current.pk
