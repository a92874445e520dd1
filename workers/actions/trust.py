"""The crowd's trust policy: each QA report moves its workers' trust, once per assignment.

Trust lives on the work's ``Annotator`` (the consensus weighs boxes by it); the crowd decides how it
moves (``sane.qa.trust_update``: gold counts more than agreement). ``TrustChange`` is the key: an
assignment moves its annotator's trust once, from the first report that scored it, however many
reports its task gets and however often this runs.
"""

from __future__ import annotations

from django.db import IntegrityError, transaction

from sane.qa import trust_update
from tasks.actions.annotators import set_trust
from tasks.models import AnnotationTask, Annotator, Assignment, QAReport
from workers.models import TrustChange


def apply_trust(report: QAReport) -> dict:
    """Move the trust of the report's annotators not moved for their assignment yet.

    Returns {"before": {assignment key: trust}, "after": {...}, "applied": [assignment ids]}.
    """
    data = report.data or {}
    if (data.get("coverage") or {}).get("partial"):  # a reviewer's early look: part of the crowd, no evidence
        return {"before": {}, "after": {}, "applied": [], "partial": True}
    keys = [k for k in (data.get("assignments") or {}) if str(k).isdigit()]
    gold, agreement = data.get("gold") or {}, data.get("agreement") or {}
    before, after, applied = {}, {}, []
    try:
        with transaction.atomic():
            rows = (Assignment.objects.filter(pk__in=[int(k) for k in keys], task_id=report.task_id,
                                              trust_change__isnull=True)
                    .exclude(annotator=None).order_by("pk"))
            rows = list(rows)
            annotators = {a.pk: a for a in Annotator.objects.select_for_update()
                          .filter(pk__in={r.annotator_id for r in rows})}
            for row in rows:
                w, annotator = str(row.pk), annotators[row.annotator_id]
                before[w] = annotator.trust
                annotator.trust = trust_update(annotator.trust, gold=gold.get(w), agreement=agreement.get(w))
                after[w] = annotator.trust
                TrustChange.objects.create(assignment=row, report=report, before=before[w], after=after[w])
                applied.append(row.pk)
            set_trust({a.pk: a.trust for a in annotators.values()})
    except IntegrityError:  # a concurrent run moved them first: nothing is left to move
        return {"before": {}, "after": {}, "applied": []}
    return {"before": before, "after": after, "applied": applied}


def apply_pending_trust(tasks=None) -> int:
    """Catch up: the latest report of every task (of ``tasks``) whose scored assignments have not
    moved their annotator's trust yet. Returns how many assignments moved."""
    qs = AnnotationTask.objects.all() if tasks is None else tasks
    pending = (qs.filter(qa_reports__isnull=False, assignments__annotator__isnull=False,
                         assignments__trust_change__isnull=True).distinct().order_by("pk"))
    moved = 0
    for task in pending:
        report = task.qa_reports.order_by("-created_at", "-pk").first()
        moved += len(apply_trust(report)["applied"])
    return moved
