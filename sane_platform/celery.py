"""The Celery app. Start a worker with ``celery -A sane_platform worker``.

Jobs are acknowledged late and re-queued when a worker dies, so every job must be idempotent and
keyed (running one twice changes nothing). JSON only, bounded retries with back-off.
"""

from __future__ import annotations

import os

from celery import Celery, Task

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "sane_platform.settings")


class SaneTask(Task):
    """Base for every job: retries transient failures a bounded number of times."""

    autoretry_for = (ConnectionError, TimeoutError)
    max_retries = 3
    retry_backoff = True
    retry_backoff_max = 60
    retry_jitter = True


# Periodic crowd jobs, run by `celery -A sane_platform beat` (one beat process per deployment).
BEAT_SCHEDULE = {
    "workers-sync-publications": {"task": "workers.sync_publications", "schedule": 300.0},
    "workers-apply-approval-policy": {"task": "workers.apply_approval_policy", "schedule": 600.0},
    "workers-retry-payments": {"task": "workers.retry_payments", "schedule": 900.0},
    "tasks-qa-sweep": {"task": "tasks.qa_sweep", "schedule": 600.0},
}

app = Celery("sane_platform", task_cls=SaneTask)
app.config_from_object("django.conf:settings", namespace="CELERY")
app.conf.update(
    task_acks_late=True,
    task_reject_on_worker_lost=True,
    task_serializer="json",
    result_serializer="json",
    accept_content=["json"],
    worker_prefetch_multiplier=1,
    task_track_started=True,
    broker_connection_retry_on_startup=True,
    # a job redelivered after a lost worker comes back after this long (Redis transport)
    broker_transport_options={"visibility_timeout": int(os.environ.get("CELERY_VISIBILITY_TIMEOUT", "3600"))},
    beat_schedule=BEAT_SCHEDULE,
    result_expires=int(os.environ.get("CELERY_RESULT_EXPIRES", str(7 * 24 * 3600))),
)
app.autodiscover_tasks(["tasks", "workers"], related_name="jobs")
