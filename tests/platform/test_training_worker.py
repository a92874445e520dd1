"""A real Celery worker runs the training job by its name, on the test database and media folder."""

from __future__ import annotations

import pytest

from tasks.actions.training import runs
from tasks.models import SegmenterModel, TrainingRun
from tests.platform.fixtures import media_dir, worker_database_url  # noqa: F401
from tests.platform.test_training_data import TINY, make_reviewed_project


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)  # the worker reads and writes the same database
def test_a_worker_trains_and_judges_a_run(celery_worker_factory, client_app, media_dir):
    project = make_reviewed_project("worker")
    run = runs.start_training(project, {**TINY, "steps": 2}, queue=False)
    celery_worker_factory(env={"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir),
                               "OMP_NUM_THREADS": "1"})
    result = client_app.send_task(runs.JOB_NAME, args=[run.pk]).get(timeout=240)
    run.refresh_from_db()
    assert result["status"] == run.status == TrainingRun.Status.DONE and result["run"] == run.pk
    assert result["judged"]["outcome"] in ("promoted", "not promoted")
    assert SegmenterModel.objects.filter(project=project, training_run=run).count() == 1
    # delivered again (a redelivery): the keyed job answers with the same result, training nothing
    again = client_app.send_task(runs.JOB_NAME, args=[run.pk]).get(timeout=120)
    assert again["judged"] == result["judged"]
