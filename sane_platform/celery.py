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


# Seconds before the Redis transport hands a job that no worker acknowledged (its worker was killed or
# lost) to another worker; kombu looks for such jobs every RESTORE_INTERVAL seconds. Every job is short
# (a frame's proposals, a scene's tracks, a task's QA, one sync or payment round: seconds; a retry's
# back-off is at most 60 s), so a lost worker's job is back within VISIBILITY_TIMEOUT + RESTORE_INTERVAL
# (250 s) of its delivery: under 5 minutes. A job that ever ran longer would be delivered twice, which
# changes nothing: every job is keyed.
VISIBILITY_TIMEOUT = 240
RESTORE_INTERVAL = 10


def visibility_timeout() -> int:
    """CELERY_VISIBILITY_TIMEOUT (seconds), else VISIBILITY_TIMEOUT."""
    raw = os.environ.get("CELERY_VISIBILITY_TIMEOUT", "")
    try:
        value = int(raw) if raw.strip() else VISIBILITY_TIMEOUT
    except ValueError:
        raise ValueError(f"CELERY_VISIBILITY_TIMEOUT must be a whole number of seconds, not {raw!r}") from None
    if value <= 0:
        raise ValueError(f"CELERY_VISIBILITY_TIMEOUT must be positive, not {value}")
    return value


def broker_transport_options() -> dict:
    """The Redis transport's redelivery: look every RESTORE_INTERVAL s (throttle 1: a real scan each time;
    kombu's default scans every 10th look, 100 s) for jobs unacknowledged for visibility_timeout() s."""
    return {"visibility_timeout": visibility_timeout(), "unacked_restore_interval": RESTORE_INTERVAL,
            "unacked_restore_throttle": 1, "unacked_mutex_expire": 60}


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
    # a job of a lost worker comes back after this long (Redis transport; see VISIBILITY_TIMEOUT)
    broker_transport_options=broker_transport_options(),
    beat_schedule=BEAT_SCHEDULE,
    result_expires=int(os.environ.get("CELERY_RESULT_EXPIRES", str(7 * 24 * 3600))),
)
app.autodiscover_tasks(["tasks", "workers"], related_name="jobs")
