"""The manager's admin for learning: model and run lists, pin / unpin / roll back, "Train a segmenter"."""

from __future__ import annotations

import pytest
from django.urls import reverse

from tasks.actions.training import runs as training_runs
from tasks.models import Project, SegmenterModel, TrainingRun

pytestmark = pytest.mark.django_db

SCORES = {"deployed": {"oneclick_recall_50": 0.625, "proposal_ap": 0.4, "oneclick_segmenter": "hybrid"},
          "spread": {"oneclick_recall_50": 0.01, "proposal_ap": 0.025}}


def model(project, tag: str, **fields) -> SegmenterModel:
    return SegmenterModel.objects.create(project=project, version=tag * 64, loss="denoise",
                                         file=f"models/{tag * 64}.pt", **fields)


@pytest.fixture
def project():
    return Project.objects.create(name="learns")


def _act(admin_client, name, action, pks) -> str:
    """Run a list action; the page it answers with (messages shown with a capital first letter)."""
    res = admin_client.post(reverse(f"admin:tasks_{name}_changelist"),
                            {"action": action, "_selected_action": pks}, follow=True)
    assert res.status_code == 200
    return res.content.decode()


def test_model_list_shows_versions_states_and_held_back_scores(admin_client, project):
    m = model(project, "a", status=SegmenterModel.Status.PROMOTED, active=True, oneclick_segmenter="hybrid",
              scores=SCORES)
    model(project, "b", status=SegmenterModel.Status.REJECTED)
    res = admin_client.get(reverse("admin:tasks_segmentermodel_changelist"))
    page = res.content.decode()
    assert res.status_code == 200
    assert "a" * 12 in page and "a" * 13 not in page  # the short version
    assert "62.5% ± 1.0" in page and "40.0% ± 2.5" in page and "not promoted" in page
    detail = admin_client.get(reverse("admin:tasks_segmentermodel_change", args=[m.pk]))
    assert detail.status_code == 200 and "oneclick_recall_50" in detail.content.decode()
    assert admin_client.get(reverse("admin:tasks_segmentermodel_add")).status_code == 403


def test_run_list_shows_progress_checkpoint_and_outcome(admin_client, project):
    running = TrainingRun.objects.create(project=project, status=TrainingRun.Status.RUNNING, progress=0.4,
                                         message="seed 0: step 120 of 300", checkpoint_step=100, resumed=1)
    done = TrainingRun.objects.create(project=Project.objects.create(name="other"), status=TrainingRun.Status.DONE,
                                      progress=1.0, result={"judged": {"outcome": "not promoted"}})
    page = admin_client.get(reverse("admin:tasks_trainingrun_changelist")).content.decode()
    assert "seed 0: step 120 of 300" in page and '<progress value="40"' in page and "not promoted" in page
    for run in (running, done):
        assert admin_client.get(reverse("admin:tasks_trainingrun_change", args=[run.pk])).status_code == 200


def test_pin_unpin_and_roll_back(admin_client, project):
    first = model(project, "a")
    second = model(project, "b")
    res = _act(admin_client, "segmentermodel", "pin_model", [first.pk, second.pk])
    assert "Select exactly one model" in res
    assert not SegmenterModel.objects.filter(active=True).exists()
    _act(admin_client, "segmentermodel", "pin_model", [first.pk])
    _act(admin_client, "segmentermodel", "pin_model", [second.pk])
    second.refresh_from_db()
    assert second.active and second.pinned
    assert not SegmenterModel.objects.get(pk=first.pk).active
    _act(admin_client, "segmentermodel", "unpin_model", [second.pk])
    second.refresh_from_db()
    assert second.active and not second.pinned
    res = _act(admin_client, "segmentermodel", "roll_back", [second.pk])
    assert "rolled back; it now uses" in res
    assert SegmenterModel.objects.get(active=True) == first
    _act(admin_client, "segmentermodel", "roll_back", [first.pk])
    assert not SegmenterModel.objects.filter(active=True).exists()  # back to the geometric segmenter
    res = _act(admin_client, "segmentermodel", "roll_back", [first.pk])
    assert "Learns: no active model" in res


def test_project_list_names_its_segmenter(admin_client, project):
    url = reverse("admin:tasks_project_changelist")
    assert "geometric" in admin_client.get(url).content.decode()
    model(project, "c", active=True, pinned=True, oneclick_segmenter="learned")
    assert f"denoise-{'c' * 12} (learned one-click, pinned)" in admin_client.get(url).content.decode()


def test_train_action_starts_a_run_or_says_why_not(admin_client, project, monkeypatch):
    res = _act(admin_client, "project", "train_segmenter", [project.pk])
    assert 'class="error"' in res  # nothing accepted yet: the run is refused, with the reason
    assert not TrainingRun.objects.exists()
    started = []

    def fake_start(p, settings=None):
        started.append(p)
        return TrainingRun.objects.create(project=p)

    monkeypatch.setattr(training_runs, "start_training", fake_start)
    res = _act(admin_client, "project", "train_segmenter", [project.pk])
    assert started == [project] and "training run" in res
    monkeypatch.undo()
    monkeypatch.setattr(training_runs, "training_frames", lambda project, **kw: None)  # data is there
    res = _act(admin_client, "project", "train_segmenter", [project.pk])
    assert "already has training run" in res  # busy: the queued run is named
    assert TrainingRun.objects.count() == 1
