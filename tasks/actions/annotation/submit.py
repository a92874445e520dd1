"""Submit: every frame visited, the assignment ends, and the submission is announced.

Receivers of ``tasks.signals.assignment_submitted`` (the work's QA, the crowd) act on it; the crowd's
answer (a completion code, a form to post inside MTurk's frame) goes back to the annotator.
"""

from __future__ import annotations

import logging

from django.db import transaction
from django.utils import timezone

from tasks import signals
from tasks.actions.annotation.assignment import ensure_open, frame_indices
from tasks.actions.annotation.boxes import _record
from tasks.actions.annotation.errors import AnnotationError
from tasks.models import Assignment, Box
from tasks.timing import active_seconds

log = logging.getLogger(__name__)


def submit(assignment: Assignment) -> dict:
    """Check every frame was visited, then end the assignment (status submitted, submitted_at,
    active_seconds). The crowd side is told afterwards (its answer, e.g. a completion code, is
    passed back to the annotator)."""
    with transaction.atomic():
        row = Assignment.objects.select_for_update().select_related("task").get(pk=assignment.pk)
        ensure_open(row)
        missing = sorted(set(frame_indices(row)) - set(int(i) for i in row.visited_frames or []))
        if missing:
            shown = ", ".join(str(i) for i in missing[:10]) + (" ..." if len(missing) > 10 else "")
            raise AnnotationError(f"Visit every frame before submitting: frame(s) {shown} not visited yet.",
                                  missing=missing)
        row.active_seconds = active_seconds(row)
        row.status = Assignment.Status.SUBMITTED
        row.submitted_at = timezone.now()
        row.save(update_fields=["active_seconds", "status", "submitted_at"])
        _record(row, "submit", data={"boxes": Box.objects.filter(assignment=row, deleted=False).count()})
    assignment.status, assignment.submitted_at, assignment.active_seconds = row.status, row.submitted_at, \
        row.active_seconds
    out = {"status": row.status, "submitted_at": row.submitted_at.isoformat(), "active_seconds": row.active_seconds,
           "boxes": Box.objects.filter(assignment=row, deleted=False).count(), "crowd": _announce(row)}
    return out


def _announce(assignment: Assignment) -> dict:
    """Tell the receivers; their answers for the page, merged. A failing receiver is logged and
    reported, never undoes the submission (the crowd side retries on its own)."""
    out: dict = {}
    for _receiver, answer in signals.assignment_submitted.send_robust(sender=Assignment, assignment=assignment):
        if isinstance(answer, Exception):
            log.error("a receiver of assignment_submitted failed for assignment %s: %r", assignment.pk, answer,
                      exc_info=(type(answer), answer, answer.__traceback__))
            out["error"] = f"{answer.__class__.__name__}: {answer}"
        elif isinstance(answer, dict):
            out.update(answer)
    return out
