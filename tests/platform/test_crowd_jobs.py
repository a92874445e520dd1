"""The crowd's Celery jobs: registered under their schedule's names, and run by a real worker process
(approval policy, sync), idempotent when run again."""

from __future__ import annotations

import pytest
from django.utils import timezone

from sane_platform.celery import BEAT_SCHEDULE
from tasks.models import Assignment
from tests.platform.fixtures import worker_database_url
from tests.platform.test_crowd_fixtures import crowd_settings, make_task  # noqa: F401
from workers.actions.publishing import publish_project
from workers.models import CrowdAssignment, Payment, Publication, Worker


def test_scheduled_jobs_are_registered():
    from sane_platform.celery import app

    app.loader.import_default_modules()
    for entry in BEAT_SCHEDULE.values():
        assert entry["task"] in app.tasks
    assert "workers.sync_publication" in app.tasks


def _submitted(pub, name, **qa):
    worker = Worker.objects.create(external_id=name)
    a = Assignment.objects.create(task=pub.task, annotator=worker.annotator, status=Assignment.Status.SUBMITTED,
                                  submitted_at=timezone.now(), **qa)
    CrowdAssignment.objects.create(assignment=a, publication=pub, external_id=f"b-{name}", submitted_at=timezone.now())
    return a


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)
def test_policy_and_sync_on_a_real_worker(celery_worker_factory, client_app, crowd_settings):
    task = make_task(wanted=2)
    publish_project(task.scene.project, "builtin")
    pub = Publication.objects.get()
    good = _submitted(pub, "good", agreement_iou=0.9, gold_iou=0.8, gold_recall=1.0)
    bad = _submitted(pub, "bad", agreement_iou=0.1, gold_iou=0.1, gold_recall=0.0)
    celery_worker_factory(env={"DATABASE_URL": worker_database_url()})

    first = client_app.send_task("workers.apply_approval_policy", kwargs={"task_id": task.pk}).get(timeout=120)
    assert (first["approve"], first["reject"], first["errors"]) == (1, 1, [])
    again = client_app.send_task("workers.apply_approval_policy", kwargs={"task_id": task.pk}).get(timeout=120)
    assert again["approve"] == again["reject"] == 0
    synced = client_app.send_task("workers.sync_publications").get(timeout=120)
    assert synced["synced"] == 1 and synced["errors"] == []
    assert client_app.send_task("workers.retry_payments").get(timeout=120) == {"sent": 0, "errors": []}

    good.refresh_from_db(), bad.refresh_from_db()
    assert good.status == "approved" and bad.status == "rejected"
    assert list(Payment.objects.values_list("assignment_id", "kind", "status")) == [(good.pk, "reward", "sent")]
