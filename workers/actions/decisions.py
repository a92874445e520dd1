"""Approve, reject and pay bonuses: every call recorded before it is made, confirmed after, idempotent.

Approval pays the reward, so it goes through a ``Payment`` row keyed ``reward-<assignment>``; a bonus is a
``Payment`` keyed ``bonus-<assignment>-<label>`` (the key is also MTurk's UniqueRequestToken). Calling any
of these again after success changes nothing and calls nothing; after a failure it retries the same row.
A failure is recorded on the row and raised to the caller, never swallowed.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from django.db import transaction
from django.db.models import F
from django.utils import timezone

from tasks.models import Assignment
from workers.actions.publishing import backend_for, fee_backend
from workers.backends.base import CrowdBackend
from workers.errors import CrowdError, CrowdRequestError
from workers.models import CrowdAssignment, CrowdPolicy, Payment, worker_of

log = logging.getLogger(__name__)

DECIDABLE = (Assignment.Status.SUBMITTED, Assignment.Status.APPROVED, Assignment.Status.REJECTED)


def _backend(crowd: CrowdAssignment, backend: CrowdBackend | None) -> CrowdBackend:
    if backend is not None:
        return backend
    return backend_for(crowd.publication)


def _locked_crowd(assignment: Assignment) -> CrowdAssignment:
    crowd = CrowdAssignment.objects.select_for_update(of=("self",)) \
        .select_related("publication", "assignment__annotator").filter(assignment_id=assignment.pk).first()
    if crowd is None:
        raise CrowdError(f"assignment {assignment.pk} did not come from a crowd backend")
    return crowd


def _rejection_sent(crowd: CrowdAssignment) -> bool:
    sent = crowd.decision_state == CrowdAssignment.CallState.SENT
    return sent and crowd.decision == CrowdAssignment.Decision.REJECTED


def reward_key(assignment: Assignment) -> str:
    return f"reward-{assignment.pk}"


def bonus_key(assignment: Assignment, label: str) -> str:
    return f"bonus-{assignment.pk}-{label}"[:64]


def _send(payment: Payment, call: Callable[[], None], crowd: CrowdAssignment | None = None) -> Payment:
    """Make the money-moving call for a recorded payment and record its outcome."""
    Payment.objects.filter(pk=payment.pk).update(attempts=F("attempts") + 1)
    try:
        call()
    except CrowdError as exc:
        Payment.objects.filter(pk=payment.pk).update(status=Payment.Status.FAILED, last_error=exc.message)
        if crowd is not None:
            CrowdAssignment.objects.filter(pk=crowd.pk).update(decision_state=CrowdAssignment.CallState.FAILED,
                                                               decision_error=exc.message)
        log.error("%s %s for assignment %s failed: %s", payment.kind, payment.key, payment.assignment_id, exc.message)
        raise
    now = timezone.now()
    Payment.objects.filter(pk=payment.pk).update(status=Payment.Status.SENT, sent_at=now, last_error="")
    if crowd is not None:
        CrowdAssignment.objects.filter(pk=crowd.pk).update(decision_state=CrowdAssignment.CallState.SENT,
                                                           decision_error="")
    payment.refresh_from_db()
    return payment


def approve(assignment: Assignment, feedback: str = "", by: str = "policy", reason: str = "",
            backend: CrowdBackend | None = None) -> Payment:
    """Approve the assignment and pay its reward (once)."""
    with transaction.atomic():
        crowd = _locked_crowd(assignment)
        current = Assignment.objects.get(pk=assignment.pk)
        if current.status not in DECIDABLE:
            raise CrowdError(f"assignment {assignment.pk} is {current.status}: only submitted work is approved")
        if _rejection_sent(crowd):
            raise CrowdError(f"assignment {assignment.pk} was already rejected")
        if crowd.decision != CrowdAssignment.Decision.APPROVED:
            _record_decision(crowd, CrowdAssignment.Decision.APPROVED, feedback, reason, by)
        pub = crowd.publication
        payment, _ = Payment.objects.get_or_create(
            key=reward_key(assignment),
            defaults={"kind": Payment.Kind.REWARD, "worker": worker_of(current), "assignment": current,
                      "backend": pub.backend, "sandbox": pub.sandbox, "amount_cents": pub.reward_cents,
                      "fee_cents": pub.fee_cents, "reason": "reward for the approved assignment",
                      "note": "" if pub.backend in ("mturk", "prolific")
                      else "ledger: paid out through the marketplace"})
    if payment.status != Payment.Status.SENT:
        payment = _send(payment, lambda: _backend(crowd, backend).approve(crowd.external_id, crowd.feedback), crowd)
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.APPROVED)
    return payment



def _record_decision(crowd: CrowdAssignment, decision: str, feedback: str, reason: str, by: str) -> None:
    """Store the decision before the backend call, so a retry knows what was decided and by whom."""
    crowd.decision = decision
    crowd.feedback = feedback
    crowd.decision_reason = reason
    crowd.decided_at = timezone.now()
    crowd.decided_by = by
    crowd.decision_state = CrowdAssignment.CallState.PENDING
    crowd.save()

def reject(assignment: Assignment, feedback: str, by: str = "policy", reason: str = "",
           backend: CrowdBackend | None = None, category: str = "") -> CrowdAssignment:
    """Reject with feedback the worker sees (required); once approval was sent, rejection is refused.
    ``category``: Prolific's rejection category (empty: the crowd policy's); a rejection the backend would
    refuse (Prolific: no category, a message under 100 characters) is refused before anything is recorded."""
    if not (feedback or "").strip():
        raise CrowdRequestError("a rejection needs feedback that tells the worker what was wrong")
    with transaction.atomic():
        crowd = _locked_crowd(assignment)
        current = Assignment.objects.get(pk=assignment.pk)
        if current.status not in DECIDABLE:
            raise CrowdError(f"assignment {assignment.pk} is {current.status}: only submitted work is rejected")
        if Payment.objects.filter(key=reward_key(assignment)).exclude(status=Payment.Status.FAILED).exists():
            raise CrowdError(f"assignment {assignment.pk} was already approved")
        if _rejection_sent(crowd):
            return crowd
        chosen = _backend(crowd, backend)
        if crowd.publication.backend == "prolific" and not category:
            category = CrowdPolicy.for_project(current.task.scene.project).prolific_rejection_category
        chosen.check_rejection(feedback, category)
        crowd.rejection_category = category if crowd.publication.backend == "prolific" else ""
        _record_decision(crowd, CrowdAssignment.Decision.REJECTED, feedback, reason, by)
    try:
        chosen.reject(crowd.external_id, feedback, category=crowd.rejection_category)
    except CrowdError as exc:
        CrowdAssignment.objects.filter(pk=crowd.pk).update(decision_state=CrowdAssignment.CallState.FAILED,
                                                           decision_error=exc.message)
        log.error("rejecting assignment %s failed: %s", assignment.pk, exc.message)
        raise
    CrowdAssignment.objects.filter(pk=crowd.pk).update(decision_state=CrowdAssignment.CallState.SENT, decision_error="")
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.REJECTED)
    crowd.refresh_from_db()
    return crowd


def hold(assignment: Assignment, reason: str, by: str = "policy") -> CrowdAssignment:
    """Leave the decision to a person (no call is made)."""
    with transaction.atomic():
        crowd = _locked_crowd(assignment)
        if crowd.decision == CrowdAssignment.Decision.NONE:
            crowd.decision = CrowdAssignment.Decision.HELD
            crowd.decision_reason = reason
            crowd.decided_at = timezone.now()
            crowd.decided_by = by
            crowd.save()
    return crowd


def send_bonus(assignment: Assignment, amount_cents: int, reason: str, label: str = "bonus",
               backend: CrowdBackend | None = None) -> Payment:
    """Pay a bonus once per (assignment, label); only approved work earns one."""
    if amount_cents <= 0:
        raise CrowdRequestError("a bonus must be positive")
    if not (reason or "").strip():
        raise CrowdRequestError("a bonus needs a reason the worker sees")
    with transaction.atomic():
        crowd = _locked_crowd(assignment)
        current = Assignment.objects.get(pk=assignment.pk)
        if current.status != Assignment.Status.APPROVED:
            raise CrowdError(f"assignment {assignment.pk} is {current.status}: only approved work earns a bonus")
        pub = crowd.publication
        payment, _ = Payment.objects.get_or_create(
            key=bonus_key(assignment, label),
            defaults={"kind": Payment.Kind.BONUS, "worker": worker_of(current), "assignment": current,
                      "backend": pub.backend, "sandbox": pub.sandbox, "amount_cents": int(amount_cents),
                      "fee_cents": fee_backend(pub.backend, pub.sandbox, CrowdPolicy.for_project(
                          current.task.scene.project)).fee_cents(int(amount_cents), 1),
                      "reason": reason})
    if payment.status == Payment.Status.SENT:
        return payment
    chosen = _backend(crowd, backend)
    if getattr(chosen, "two_step_bonus", False):
        return _two_step_bonus(payment, crowd, chosen)
    worker_id = worker_of(crowd.assignment).external_id
    return _send(payment, lambda: _backend(crowd, backend).bonus(worker_id, crowd.external_id, payment.amount_cents,
                                                                 payment.reason, payment.key))


def _two_step_bonus(payment: Payment, crowd: CrowdAssignment, backend) -> Payment:
    """Prolific: set the bonus up (pays nothing; its id recorded), record the pay call, make it once.

    The pay call is not idempotent, so ``pay_sent_at`` is committed before it is made and a retry never makes
    it again: after a pay call that failed without an answer (a time-out, a 5xx) the retry asks Prolific
    whether the submission shows the bonus and confirms it, else says so and waits for a person."""
    pub = crowd.publication
    Payment.objects.filter(pk=payment.pk).update(attempts=F("attempts") + 1)

    def failed(exc: CrowdError, note: str = "") -> None:
        Payment.objects.filter(pk=payment.pk).update(status=Payment.Status.FAILED, last_error=exc.message,
                                                     **({"note": note} if note else {}))
        log.error("bonus %s for assignment %s: %s", payment.key, payment.assignment_id, exc.message)

    if payment.pay_sent_at is not None:  # paid before, or maybe: look, never pay again
        try:
            seen = backend.bonus_paid(crowd.external_id, payment.amount_cents)
        except CrowdError as exc:
            failed(exc)
            raise
        if not seen:
            exc = CrowdError(f"bonus {payment.key}: the pay call was made at {payment.pay_sent_at:%Y-%m-%d %H:%M} "
                             "UTC without a clear answer and Prolific does not show the bonus on the submission "
                             "yet (it pays within minutes); it is not sent again: sync later, or check the "
                             "submission on Prolific", code="pay-unconfirmed")
            failed(exc, note="pay call made once; awaiting Prolific's confirmation")
            raise exc
        return _confirm(payment, "confirmed on the submission")
    if not payment.external_id:
        try:
            set_up = backend.bonus_set_up(pub.external_id, crowd.external_id, payment.amount_cents)
        except CrowdError as exc:
            failed(exc)
            raise
        Payment.objects.filter(pk=payment.pk).update(external_id=str(set_up["id"]))
        payment.external_id = str(set_up["id"])
    now = timezone.now()
    with transaction.atomic():  # the pay call is recorded, committed, before it is made
        if Payment.objects.filter(pk=payment.pk, pay_sent_at__isnull=True).update(pay_sent_at=now) != 1:
            raise CrowdError(f"bonus {payment.key} is being paid by another request")
    try:
        backend.bonus_pay(payment.external_id)
    except CrowdError as exc:
        from workers.backends.prolific import processed_maybe

        if not processed_maybe(exc):  # refused before it was carried out: paying later is safe
            Payment.objects.filter(pk=payment.pk).update(pay_sent_at=None)
            failed(exc)
        else:
            failed(exc, note="pay call made once without an answer: confirmed by a later retry, never re-sent")
        raise
    return _confirm(payment, "")


def _confirm(payment: Payment, note: str) -> Payment:
    Payment.objects.filter(pk=payment.pk).update(status=Payment.Status.SENT, sent_at=timezone.now(), last_error="",
                                                 **({"note": note} if note else {}))
    payment.refresh_from_db()
    return payment


def retry_payment(payment: Payment, backend: CrowdBackend | None = None) -> Payment:
    """Re-send a payment that is not confirmed, with its original key."""
    if payment.status == Payment.Status.SENT:
        return payment
    assignment = payment.assignment
    if payment.kind == Payment.Kind.REWARD:
        crowd = CrowdAssignment.objects.get(assignment=assignment)
        return approve(assignment, crowd.feedback, by=crowd.decided_by or "retry", reason=crowd.decision_reason,
                       backend=backend)
    return send_bonus(assignment, payment.amount_cents, payment.reason, label=payment.key.split("-", 2)[-1],
                      backend=backend)
