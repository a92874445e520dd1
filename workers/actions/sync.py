"""Bring our records in line with the backend: assignments and their state, expiries.

Idempotent by construction: every row is an upsert keyed by (publication, backend assignment id), and a
decision the backend made by itself (MTurk's auto-approval after the delay) is recorded once, with its
payment marked confirmed, so the ledger stays complete without a second call.
"""

from __future__ import annotations

import logging
from datetime import timedelta

from django.db import transaction
from django.db.models import Q
from django.utils import timezone

from tasks.actions.experiments import configuration_for
from tasks.models import Assignment
from tasks.qa_jobs import assignments_ended
from workers.actions.publishing import backend_for
from workers.backends.base import CrowdBackend, RemoteAssignment
from workers.models import CrowdAssignment, Payment, Publication, Worker, worker_of

log = logging.getLogger(__name__)

OPEN = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS)


def expire_overdue(pub: Publication, now=None) -> int:
    """Built-in assignments started longer ago than the allowed duration and not submitted: expired.
    QA no longer waits for them: where that was the last thing it waited for, it is queued now."""
    now = now or timezone.now()
    cutoff = now - timedelta(seconds=pub.assignment_duration_s)
    n = Assignment.objects.filter(crowd__publication=pub, status__in=OPEN, created_at__lt=cutoff) \
        .update(status=Assignment.Status.EXPIRED)
    if n:
        assignments_ended([pub.task])
    return n


def _record_remote_decision(crowd: CrowdAssignment, remote: RemoteAssignment) -> bool:
    """MTurk approved or rejected by itself (or in its own web UI): record it, call nothing."""
    assignment = crowd.assignment
    now = timezone.now()
    if remote.status == "Approved":
        pub = crowd.publication
        payment, made = Payment.objects.get_or_create(
            key=f"reward-{assignment.pk}",
            defaults={"kind": Payment.Kind.REWARD, "worker": worker_of(assignment), "assignment": assignment,
                      "backend": pub.backend, "sandbox": pub.sandbox, "amount_cents": pub.reward_cents,
                      "fee_cents": pub.fee_cents, "reason": "reward for the approved assignment",
                      "status": Payment.Status.SENT, "sent_at": now, "note": "approved at the backend"})
        if not made and payment.status != Payment.Status.SENT:
            Payment.objects.filter(pk=payment.pk).update(status=Payment.Status.SENT, sent_at=now, last_error="",
                                                         note="confirmed by sync")
        changed = made or payment.status != Payment.Status.SENT or crowd.decision != CrowdAssignment.Decision.APPROVED
        if crowd.decision != CrowdAssignment.Decision.APPROVED:
            crowd.decision, crowd.decided_by, crowd.decided_at = CrowdAssignment.Decision.APPROVED, "backend", now
            crowd.decision_reason = crowd.decision_reason or "approved at the backend (auto-approval or by hand)"
        crowd.decision_state = CrowdAssignment.CallState.SENT
        Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.APPROVED)
        return changed
    if remote.status == "Rejected":
        changed = crowd.decision != CrowdAssignment.Decision.REJECTED
        if changed:
            crowd.decision, crowd.decided_by, crowd.decided_at = CrowdAssignment.Decision.REJECTED, "backend", now
            crowd.feedback = crowd.feedback or remote.raw.get("RequesterFeedback", "")
            crowd.decision_reason = crowd.decision_reason or "rejected at the backend"
        crowd.decision_state = CrowdAssignment.CallState.SENT
        Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.REJECTED)
        return changed
    return False


def _unknown(pub: Publication, remote: RemoteAssignment) -> CrowdAssignment:
    """An assignment the backend knows and we do not (the page never loaded, or lost data): made visible."""
    worker, _ = Worker.objects.get_or_create(backend=pub.backend, external_id=remote.worker_id or "unknown")
    assignment = Assignment.objects.create(task=pub.task, annotator=worker.annotator,
                                           tool_config=configuration_for(pub.task, annotator=worker.annotator))
    return CrowdAssignment.objects.create(
        assignment=assignment, publication=pub, external_id=remote.external_id, remote_status=remote.status,
        decision=CrowdAssignment.Decision.HELD, decided_by="sync", decided_at=timezone.now(),
        decision_reason="the backend has this assignment but no work was saved here: decide by hand")


def sync_publication(pub: Publication, backend: CrowdBackend | None = None) -> dict:
    """Fetch the backend's assignments of one publication and record what changed."""
    summary = {"publication": pub.pk, "seen": 0, "created": 0, "decided_remotely": 0, "expired": 0}
    if pub.status not in (Publication.Status.PUBLISHED, Publication.Status.EXPIRED) or not pub.external_id:
        return summary
    summary["expired"] = expire_overdue(pub)
    backend = backend or backend_for(pub)
    remote_rows = backend.assignments(pub.external_id) if pub.backend != "builtin" else []
    now = timezone.now()
    for remote in remote_rows:
        summary["seen"] += 1
        with transaction.atomic():
            crowd = CrowdAssignment.objects.select_for_update(of=("self",)) \
                .select_related("assignment", "publication") \
                .filter(publication=pub, external_id=remote.external_id).first()
            if crowd is None:
                crowd = _unknown(pub, remote)
                summary["created"] += 1
            summary["decided_remotely"] += int(_record_remote_decision(crowd, remote))
            crowd.remote_status = remote.status
            crowd.synced_at = now
            crowd.save()
    updates = {"last_synced_at": now}
    if pub.status == Publication.Status.PUBLISHED and pub.expires_at and pub.expires_at <= now:
        updates["status"] = Publication.Status.EXPIRED
    Publication.objects.filter(pk=pub.pk).update(**updates)
    return summary


def publications_to_sync():
    """Published ones, and expired ones that still have undecided work."""
    return Publication.objects.filter(
        Q(status=Publication.Status.PUBLISHED)
        | Q(status=Publication.Status.EXPIRED, crowd_assignments__decision=CrowdAssignment.Decision.NONE)).distinct()
