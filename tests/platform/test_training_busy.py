"""One training run per project: a second run is refused, and a second job for the project answers "busy"
at once while another process holds the project's lock (the lock dies with that process)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import psycopg
import pytest
from django.db import IntegrityError, connection, transaction

from tasks import training_jobs
from tasks.actions.training import lock, runs
from tasks.models import AnnotationTask, Project, SegmenterModel, TrainingRun
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_training_data import TINY, make_reviewed_project

pytestmark = pytest.mark.django_db


@pytest.fixture
def project(media_dir):
    return make_reviewed_project("busy")


def _other_connection():
    """A second PostgreSQL session on the test database (another process's, as far as locks go)."""
    s = connection.settings_dict
    return psycopg.connect(host=s["HOST"] or "127.0.0.1", port=s["PORT"] or 5432, user=s["USER"],
                           password=s.get("PASSWORD") or None, dbname=s["NAME"], autocommit=True)


def test_a_second_run_for_a_project_is_refused(project):
    first = runs.start_training(project, TINY, queue=False)
    assert first.status == TrainingRun.Status.QUEUED and first.settings["seeds"] == [0]
    with pytest.raises(runs.TrainingBusy, match=f"training run {first.pk}"):
        runs.start_training(project, TINY)
    with pytest.raises(IntegrityError), transaction.atomic():  # the database refuses one too
        TrainingRun.objects.create(project=project, status=TrainingRun.Status.RUNNING)
    assert TrainingRun.objects.filter(project=project).count() == 1
    # another project trains meanwhile
    other = make_reviewed_project("other")
    assert runs.start_training(other, TINY, queue=False).pk != first.pk


def test_a_job_for_a_busy_project_returns_at_once(project, monkeypatch):
    if connection.vendor != "postgresql":
        pytest.skip("the advisory lock is PostgreSQL's (SQLite uses a file lock, tested below)")
    run = runs.start_training(project, TINY, queue=False)
    with _other_connection() as other:
        other.execute("SELECT pg_advisory_lock(%s, %s)", (lock.LOCK_NAMESPACE, project.pk))
        result = runs.run_training(run.pk)
        assert result["busy"] and result["run"] == run.pk
        run.refresh_from_db()
        assert run.status == TrainingRun.Status.QUEUED and run.resumed == 0 and not run.started_at
        assert not SegmenterModel.objects.exists()
        # a delivery by a worker asks again later with a fresh message (it may be the one that resumes)
        sent = []
        monkeypatch.setattr(training_jobs.train_segmenter, "apply_async", lambda *a, **kw: sent.append((a, kw)))
        assert training_jobs.train_segmenter(run.pk)["busy"]
        assert sent == [(((run.pk,),), {"countdown": 120})]
    # the other session ended: its lock went with it (the server lets go once the session's backend exits)
    assert _acquired_within(project.pk, seconds=30)


def _acquired_within(project_id: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        with lock.project_lock(project_id) as held:
            if held:
                return True
        time.sleep(0.05)
    return False


def test_with_a_broker_the_job_is_sent_by_name_after_the_commit(project, monkeypatch,
                                                                django_capture_on_commit_callbacks):
    from sane_platform.celery import app

    sent = []
    monkeypatch.setattr(runs.current_app, "send_task", lambda name, args: sent.append((name, args)))
    app.conf.task_always_eager = False  # a broker: the autouse fixture restores eager mode afterwards
    with django_capture_on_commit_callbacks(execute=True):
        run = runs.start_training(project, TINY)
        assert sent == []  # not before the run's row is committed
    app.conf.task_always_eager = True
    assert sent == [("tasks.train_segmenter", [run.pk])]
    assert training_jobs.train_segmenter.name == runs.JOB_NAME
    assert run.status == TrainingRun.Status.QUEUED


def test_with_no_broker_a_request_returns_while_a_thread_trains(project, monkeypatch):
    """Outside a transaction (a web request) the run trains in a background thread of this process."""
    ran = threading.Event()
    monkeypatch.setattr(runs, "connection", SimpleNamespace(in_atomic_block=False, close=lambda: None))
    monkeypatch.setattr(runs, "run_training", lambda run_id: ran.set())
    run = TrainingRun.objects.create(project=project)
    assert runs.queue_training(run.pk) == "background"
    assert ran.wait(timeout=30)


def test_a_finished_run_answers_with_its_result(project):
    run = TrainingRun.objects.create(project=project, status=TrainingRun.Status.DONE, message="done before",
                                     result={"judged": {"outcome": "not promoted"}})
    assert runs.run_training(run.pk) == {"run": run.pk, "status": "done", "message": "done before",
                                         "judged": {"outcome": "not promoted"}}
    failed = TrainingRun.objects.create(project=project, status=TrainingRun.Status.FAILED, message="no frames")
    assert runs.run_training(failed.pk)["status"] == "failed"


def test_the_file_lock_without_postgresql(monkeypatch, settings, tmp_path):
    settings.VAR_DIR = tmp_path
    monkeypatch.setattr(lock.connection, "vendor", "sqlite")
    with lock.project_lock(7) as first:
        with lock.project_lock(7) as second, lock.project_lock(8) as other_project:
            assert first and not second and other_project
    with lock.project_lock(7) as again:
        assert again


def test_a_bad_run_fails_with_its_reason(project):
    run = runs.start_training(project, TINY, queue=False)
    Project.objects.filter(pk=project.pk).update(holdback_share=0.0)
    AnnotationTask.objects.filter(scene__project=project).update(gold_frames=[])
    result = runs.run_training(run.pk)
    run.refresh_from_db()
    assert result["status"] == run.status == TrainingRun.Status.FAILED
    assert "holds no frame back" in run.message and run.finished_at
