"""Celery jobs of the QA module (imported by tasks.jobs so workers register them).

The submit flow calls ``assignment_submitted`` (or ``queue_task_qa``); when the task's last wanted
assignment is in, the QA job runs after the transaction commits. ``qa_sweep`` is the safety net a
periodic schedule (Celery beat) can run: it (re)computes every complete task, which is a no-op for
tasks whose report is current.
"""

from __future__ import annotations

import importlib.util
import logging

from celery import shared_task
from django.db import transaction

log = logging.getLogger(__name__)


@shared_task(name="tasks.qa_task")
def run_task_qa_job(task_id: int) -> dict:
    """Store the task's QA report; a new report then runs the crowd's approval policy on the task."""
    from tasks.actions.qa import run_task_qa

    out = run_task_qa(task_id)
    if not out.get("skipped"):
        out["policy"] = _approval_policy(task_id)
    return out


def _approval_policy(task_id: int):
    """Queue the crowd app's approval policy for the task (when that app has it). A failure is
    logged, not raised: the report is stored, and the policy's periodic run picks the task up."""
    if importlib.util.find_spec("workers.jobs") is None:
        return None
    from workers import jobs

    job = getattr(jobs, "apply_approval_policy", None)
    if job is None:
        return None
    try:
        result = job.delay(task_id=task_id)
    except Exception as exc:  # noqa: BLE001 - see the docstring
        log.exception("approval policy after QA of task %s failed", task_id)
        return {"error": f"{exc.__class__.__name__}: {exc}"}
    return {"queued": result.id}


@shared_task(name="tasks.qa_sweep")
def qa_sweep(project_id: int | None = None) -> dict:
    """Run QA for every complete task (of one project, or all); keyed, so current ones are skipped."""
    from tasks.actions.qa import run_task_qa
    from tasks.models import AnnotationTask
    from tasks.qa import is_complete

    tasks = AnnotationTask.objects.all() if project_id is None else AnnotationTask.objects.filter(
        scene__project_id=project_id)
    made = skipped = 0
    for task in tasks.order_by("pk"):
        if not is_complete(task):
            continue
        out = run_task_qa(task.pk)
        if out.get("skipped"):
            skipped += 1
        else:
            made += 1
            _approval_policy(task.pk)
    return {"reports": made, "unchanged": skipped}


def queue_task_qa(task, on_commit: bool = True) -> bool:
    """Queue the task's QA job when all its assignments are in; returns whether it was queued."""
    from tasks.qa import is_complete

    if not is_complete(task):
        return False
    if on_commit:
        transaction.on_commit(lambda: run_task_qa_job.delay(task.pk))
    else:
        run_task_qa_job.delay(task.pk)
    return True


def assignment_submitted(assignment, on_commit: bool = True) -> bool:
    """The hook for the submit flow: call it after an assignment's status becomes submitted."""
    return queue_task_qa(assignment.task, on_commit=on_commit)
