"""How the crowd hears the work: receivers of ``tasks.signals``, connected in WorkersConfig.ready."""

from __future__ import annotations

import logging

from tasks import signals
from workers import jobs
from workers.actions import submission
from workers.actions.trust import apply_trust
from workers.framing import frame_for_assignment

log = logging.getLogger(__name__)


def on_assignment_submitted(sender, assignment, **kwargs) -> dict:
    """The crowd side of a submission; the answer tells the page where the worker goes next."""
    return submission.on_assignment_submitted(assignment)


def on_qa_report_stored(sender, report, **kwargs) -> dict:
    """A new report moves its workers' trust, then the project's approval policy decides their pay.
    The policy job also catches up on trust, so a lost queueing is made good by its periodic run."""
    trust = apply_trust(report)
    result = jobs.apply_approval_policy.delay(task_id=report.task_id)
    return {"trust": trust, "policy": {"queued": result.id}}


def on_annotation_page(sender, response, assignment, **kwargs) -> None:
    """MTurk's worker sites may frame the page of an assignment that came from an MTurk HIT."""
    frame_for_assignment(response, assignment)


def connect() -> None:
    signals.assignment_submitted.connect(on_assignment_submitted, dispatch_uid="workers.on_assignment_submitted")
    signals.qa_report_stored.connect(on_qa_report_stored, dispatch_uid="workers.on_qa_report_stored")
    signals.annotation_page.connect(on_annotation_page, dispatch_uid="workers.on_annotation_page")
