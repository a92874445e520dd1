"""The Celery job that trains a project's segmenter (imported by tasks.jobs so workers register it).

The job is acknowledged late and re-queued when its worker is lost: the next delivery resumes the
run from its last checkpoint (``tasks.actions.training.runs.run_training``, keyed by the run). A
delivery that finds the run's project locked by a live job answers "busy" and asks again a little
later with a fresh message: when the job holding the lock dies (a SIGKILL takes the lock with it)
after the broker already handed its message out, that later message resumes the run; when the job
finishes, the later message finds the run done and stops. The recheck is shorter than the broker's
visibility timeout, so a waiting recheck is never delivered twice.

``tasks.actions.training.runs.queue_training`` sends it (by name), or with no broker runs its body
in a background thread of the web process.
"""

from __future__ import annotations

from celery import shared_task
from django.conf import settings

from tasks.actions.training import runs


@shared_task(bind=True, name="tasks.train_segmenter", acks_late=True, reject_on_worker_lost=True)
def train_segmenter(self, run_id: int) -> dict:
    result = runs.run_training(run_id)
    if result.get("busy") and not self.request.is_eager:
        delay = int(getattr(settings, "SANE_TRAINING_BUSY_RECHECK_SECONDS", 120))
        visibility = (self.app.conf.broker_transport_options or {}).get("visibility_timeout")
        if visibility:  # a waiting message held longer than this would be handed out twice
            delay = max(1, min(delay, int(visibility) // 2))
        train_segmenter.apply_async((run_id,), countdown=delay)
        result["recheck_in_s"] = delay
    return result
