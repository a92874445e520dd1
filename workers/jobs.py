"""Celery jobs of the crowd: periodic sync, the approval policy, payment retries.

Each job is keyed by what it works on and idempotent (sync upserts by backend assignment id; decisions
skip decided assignments; payments are keyed), so a redelivered job changes nothing. Failures of single
calls are recorded on their rows, logged and returned in the summary; a backend that is down
(CrowdServiceError / CrowdUnavailable) retries the whole job a bounded number of times.

The schedule (``BEAT_SCHEDULE``, run by `celery -A sane_platform beat`) lives in the project wiring,
``sane_platform/celery.py``, which names these jobs; the app does not import it.
"""

from __future__ import annotations

import logging

from celery import shared_task

from tasks.models import AnnotationTask, Project
from workers.actions.decisions import retry_payment
from workers.actions.policy import apply_policy_to_submitted
from workers.actions.sync import publications_to_sync
from workers.actions.sync import sync_publication as sync
from workers.actions.trust import apply_pending_trust
from workers.errors import CrowdError, CrowdServiceError, CrowdUnavailable
from workers.models import Payment, Publication

log = logging.getLogger(__name__)

RETRYABLE = (CrowdServiceError, CrowdUnavailable)
MAX_PAYMENT_ATTEMPTS = 6


@shared_task(name="workers.sync_publication", autoretry_for=RETRYABLE, max_retries=3, retry_backoff=True)
def sync_publication(publication_id: int) -> dict:
    pub = Publication.objects.filter(pk=publication_id).first()
    return sync(pub) if pub is not None else {"publication": publication_id, "missing": True}


@shared_task(name="workers.sync_publications")
def sync_publications() -> dict:
    """Every open publication, one after the other; one backend failing does not stop the others."""
    done, errors = [], []
    for pub in publications_to_sync():
        try:
            done.append(sync(pub))
        except CrowdError as exc:
            log.error("sync of publication %s failed: %s", pub.pk, exc.message)
            errors.append({"publication": pub.pk, "error": exc.message, "retryable": exc.retryable})
    return {"synced": len(done), "errors": errors,
            "decided_remotely": sum(d.get("decided_remotely", 0) for d in done)}


@shared_task(name="workers.apply_approval_policy")
def apply_approval_policy(task_id: int | None = None, project_id: int | None = None) -> dict:
    """Move trust still unmoved by QA reports, then approve/reject/bonus from QA results; queued with
    its task_id when a QA report is stored, and periodically for everything."""
    task = AnnotationTask.objects.filter(pk=task_id).first() if task_id else None
    project = Project.objects.filter(pk=project_id).first() if project_id else None
    scope = AnnotationTask.objects.filter(pk=task.pk) if task else \
        AnnotationTask.objects.filter(scene__project=project) if project else None
    moved = apply_pending_trust(scope)
    out = apply_policy_to_submitted(project=project, task=task)
    return {**out, "trust_moved": moved} if isinstance(out, dict) else out


@shared_task(name="workers.retry_payments")
def retry_payments() -> dict:
    """Re-send recorded payments that were not confirmed (same key: never paid twice)."""
    sent, errors = 0, []
    for payment in Payment.objects.exclude(status=Payment.Status.SENT).filter(attempts__lt=MAX_PAYMENT_ATTEMPTS):
        try:
            retry_payment(payment)
            sent += 1
        except CrowdError as exc:
            errors.append({"payment": payment.key, "error": exc.message})
    return {"sent": sent, "errors": errors}
