"""Celery jobs of the QA module (imported by tasks.jobs so workers register them).

A submission (``tasks.signals.assignment_submitted``) queues the task's QA job once its last wanted
assignment is in; the job runs after the transaction commits. ``qa_sweep`` is the safety net a
periodic schedule (Celery beat) runs: it (re)computes every complete task, a no-op for tasks whose
report is current. What follows a new report (trust, the crowd's approval policy) is up to the
receivers of ``tasks.signals.qa_report_stored``.
"""

from __future__ import annotations

from celery import shared_task
from django.db import transaction

from tasks.actions.qa import run_task_qa
from tasks.models import AnnotationTask
from tasks.qa import is_complete


@shared_task(name="tasks.qa_task")
def run_task_qa_job(task_id: int) -> dict:
    """Store the task's QA report (keyed: a current report is left as it is)."""
    return run_task_qa(task_id)


@shared_task(name="tasks.qa_sweep")
def qa_sweep(project_id: int | None = None) -> dict:
    """Run QA for every complete task (of one project, or all); keyed, so current ones are skipped."""
    tasks = AnnotationTask.objects.all() if project_id is None else AnnotationTask.objects.filter(
        scene__project_id=project_id)
    made = skipped = 0
    for task in tasks.order_by("pk"):
        if not is_complete(task):
            continue
        if run_task_qa(task.pk).get("skipped"):
            skipped += 1
        else:
            made += 1
    return {"reports": made, "unchanged": skipped}


def queue_task_qa(task, on_commit: bool = True) -> bool:
    """Queue the task's QA job when all its assignments are in; returns whether it was queued."""
    if not is_complete(task):
        return False
    if on_commit:
        transaction.on_commit(lambda: run_task_qa_job.delay(task.pk))
    else:
        run_task_qa_job.delay(task.pk)
    return True


def assignment_submitted(assignment, on_commit: bool = True) -> bool:
    """After an assignment's status becomes submitted: queue its task's QA when that is complete."""
    return queue_task_qa(assignment.task, on_commit=on_commit)


def on_assignment_submitted(sender, assignment, **kwargs) -> None:
    """Receiver of ``tasks.signals.assignment_submitted`` (connected in TasksConfig.ready)."""
    assignment_submitted(assignment)
