"""A real Celery worker SIGKILLed mid-training: the broker hands the job to the next worker, which
resumes from the run's last checkpoint and finishes it (issue 19's "survives a SIGKILLed worker").

The job is acknowledged late (``acks_late``, ``reject_on_worker_lost``), so the killed worker's
message stays unacknowledged in Redis and is restored after the visibility timeout (8 s here, so
the test does not wait the default 240 s). The kill drops the worker's database session, and with
it the project's advisory lock."""

from __future__ import annotations

import time

import pytest

from tasks.actions.training import runs
from tasks.models import SegmenterModel, TrainingRun
from tests.platform.fixtures import media_dir, worker_database_url  # noqa: F401
from tests.platform.test_training_data import TINY, make_reviewed_project

STEPS = 200  # long enough that the kill lands early in the run


def _wait(run_pk: int, done, timeout: float, what: str) -> TrainingRun:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = TrainingRun.objects.get(pk=run_pk)
        if done(run):
            return run
        time.sleep(0.2)
    raise AssertionError(f"{what} within {timeout} s; the run: {run.status} {run.message} "
                         f"checkpoint {run.checkpoint_step}")


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)  # the workers read and write the same database
def test_a_sigkilled_worker_s_training_run_is_resumed_by_the_next_worker(celery_worker_factory, client_app,
                                                                          media_dir):
    project = make_reviewed_project("killed-worker")
    run = runs.start_training(project, {**TINY, "steps": STEPS, "checkpoint_every": 5}, queue=False)
    env = {"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir), "OMP_NUM_THREADS": "1",
           "CELERY_VISIBILITY_TIMEOUT": "8"}
    first = celery_worker_factory(env=env)
    client_app.send_task(runs.JOB_NAME, args=[run.pk])
    killed = _wait(run.pk, lambda r: r.checkpoint_step > 0, 180, "no checkpoint")
    first.kill(9)
    killed.refresh_from_db()
    assert killed.status == TrainingRun.Status.RUNNING and 0 < killed.checkpoint_step < STEPS
    celery_worker_factory(env=env)
    finished = _wait(run.pk, lambda r: r.status in (TrainingRun.Status.DONE, TrainingRun.Status.FAILED), 300,
                     "the next worker did not finish the run")
    assert finished.status == TrainingRun.Status.DONE, finished.message
    assert finished.resumed >= 1 and finished.checkpoint_step == STEPS
    [model] = SegmenterModel.objects.filter(project=project, training_run=run)
    assert model.settings["steps"] == STEPS
    assert finished.result["judged"]["outcome"] in ("promoted", "not promoted")
