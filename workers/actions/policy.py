"""The approval policy: QA results (filled by the QA job) decide approval, rejection and bonuses.

Per project (``CrowdPolicy``): a submission passes when its agreement with the consensus, its IoU and its
recall on gold frames reach the thresholds. Failing work is rejected with feedback that says which check
failed (or held for a person when ``auto_reject`` is off); low-trust workers' work is held; work QA never
scored is approved after ``qa_timeout_s`` (workers are not left unpaid by a stalled QA). Applying the
policy again decides nothing twice: decided assignments are skipped and payments are keyed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from datetime import timedelta

from django.utils import timezone

from tasks.models import Assignment
from workers.actions import decisions
from workers.backends.base import CrowdBackend
from workers.errors import CrowdError
from workers.models import CrowdAssignment, CrowdPolicy, QualificationResult, worker_of

log = logging.getLogger(__name__)


@dataclass
class Verdict:
    action: str  # "approve", "reject", "hold" or "wait"
    reasons: list[str] = field(default_factory=list)
    bonus_cents: int = 0

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons)


def _below(name: str, value: float, threshold: float) -> str | None:
    return f"{name} {value:.2f} < {threshold:.2f}" if value < threshold else None


def judge(assignment: Assignment, policy: CrowdPolicy, now=None) -> Verdict:
    """What the policy says about one assignment (pure: reads, writes nothing)."""
    now = now or timezone.now()
    if assignment.status != Assignment.Status.SUBMITTED:
        return Verdict("wait", [f"assignment is {assignment.status}"])
    task = assignment.task
    needs_gold = bool(task.gold_frames)
    needs_agreement = (task.assignments_wanted or 1) > 1
    missing = []
    if needs_gold and (assignment.gold_iou is None or assignment.gold_recall is None):
        missing.append("gold scores")
    if needs_agreement and assignment.agreement_iou is None:
        missing.append("agreement")
    if missing:
        submitted = assignment.submitted_at or assignment.created_at
        if submitted and submitted + timedelta(seconds=policy.qa_timeout_s) <= now:
            return Verdict("approve" if policy.auto_approve else "hold",
                           [f"no QA result ({', '.join(missing)}) after {policy.qa_timeout_s} s"])
        return Verdict("wait", [f"waiting for QA ({', '.join(missing)})"])
    fails = [r for r in (
        _below("agreement IoU", assignment.agreement_iou, policy.min_agreement_iou)
        if assignment.agreement_iou is not None else None,
        _below("gold IoU", assignment.gold_iou, policy.min_gold_iou) if assignment.gold_iou is not None else None,
        _below("gold recall", assignment.gold_recall, policy.min_gold_recall)
        if assignment.gold_recall is not None else None,
    ) if r]
    if fails:
        return Verdict("reject" if policy.auto_reject else "hold", fails)
    worker = worker_of(assignment)
    if worker is not None and worker.trust_score < policy.min_trust:
        return Verdict("hold", [f"trust score {worker.trust_score:.2f} < {policy.min_trust:.2f}"])
    if not policy.auto_approve:
        return Verdict("hold", ["automatic approval is off"])
    bonus = 0
    if policy.bonus_cents and assignment.agreement_iou is not None \
            and assignment.agreement_iou >= policy.bonus_min_agreement_iou:
        bonus = policy.bonus_cents
    return Verdict("approve", ["passed QA"], bonus_cents=bonus)


def record_gold_qualification(assignment: Assignment, policy: CrowdPolicy) -> None:
    """The worker's 'gold' standing in the project, from their latest gold-scored assignment."""
    worker = worker_of(assignment)
    if worker is None or assignment.gold_iou is None:
        return
    passed = assignment.gold_iou >= policy.min_gold_iou and (assignment.gold_recall or 0.0) >= policy.min_gold_recall
    QualificationResult.objects.update_or_create(
        worker=worker, project=policy.project, name="gold",
        defaults={"passed": passed, "score": assignment.gold_iou, "source_assignment": assignment})


def apply_policy(assignment: Assignment, policy: CrowdPolicy | None = None,
                 backend: CrowdBackend | None = None) -> Verdict:
    """Judge one assignment and carry the verdict out (calls the backend for approve/reject/bonus)."""
    policy = policy or CrowdPolicy.for_project(assignment.task.scene.project)
    crowd = CrowdAssignment.objects.filter(assignment=assignment).first()
    if crowd is None or crowd.decision != CrowdAssignment.Decision.NONE:
        return Verdict("wait", ["already decided" if crowd else "not a crowd assignment"])
    verdict = judge(assignment, policy)
    record_gold_qualification(assignment, policy)
    if verdict.action == "approve":
        decisions.approve(assignment, by="policy", reason=verdict.reason, backend=backend)
        if verdict.bonus_cents:
            decisions.send_bonus(assignment, verdict.bonus_cents, policy.bonus_reason, label="agreement",
                                 backend=backend)
    elif verdict.action == "reject":
        feedback = f"{policy.reject_feedback.strip()} ({verdict.reason})"
        decisions.reject(assignment, feedback, by="policy", reason=verdict.reason, backend=backend)
    elif verdict.action == "hold":
        decisions.hold(assignment, verdict.reason)
    return verdict


def apply_policy_to_submitted(project=None, task=None, backend: CrowdBackend | None = None) -> dict:
    """The policy over every undecided submitted crowd assignment; a failure is recorded and reported."""
    qs = Assignment.objects.filter(status=Assignment.Status.SUBMITTED, crowd__decision=CrowdAssignment.Decision.NONE) \
        .select_related("task__scene__project", "annotator").order_by("pk")
    if project is not None:
        qs = qs.filter(task__scene__project=project)
    if task is not None:
        qs = qs.filter(task=task)
    summary = {"approve": 0, "reject": 0, "hold": 0, "wait": 0, "bonus": 0, "errors": []}
    policies: dict[int, CrowdPolicy] = {}
    for assignment in qs:
        pid = assignment.task.scene.project_id
        policy = policies.get(pid) or policies.setdefault(pid, CrowdPolicy.for_project(assignment.task.scene.project))
        try:
            verdict = apply_policy(assignment, policy, backend)
        except CrowdError as exc:
            log.error("approval policy on assignment %s: %s", assignment.pk, exc.message)
            summary["errors"].append({"assignment": assignment.pk, "error": exc.message,
                                      "retryable": exc.retryable})
            continue
        summary[verdict.action] += 1
        summary["bonus"] += int(bool(verdict.bonus_cents))
    return summary
