"""Celery jobs of the QA module (imported by tasks.jobs so workers register them).

A task's QA runs by itself once QA waits for nobody (``tasks.qa.readiness``: the crowd's wanted
submissions are in and no crowd assignment is still open; a staff user's own assignment is never
waited for). Whatever happened last queues it: a submission (``tasks.signals.assignment_submitted``),
or open assignments that ended without one (the crowd's expiry calls ``assignments_ended``). The job
runs after the transaction commits and is keyed (``tasks.actions.qa.run_task_qa``): queued twice, it
stores one report. ``qa_sweep`` is the safety net a periodic schedule (Celery beat) runs: it
(re)computes every complete task, a no-op for tasks whose report is current. What follows a new
report (trust, the crowd's approval policy) is up to the receivers of ``tasks.signals.qa_report_stored``.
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
    """Queue the task's QA job when QA waits for nobody (``tasks.qa.is_complete``); returns whether it
    was queued."""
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


def assignments_ended(tasks, on_commit: bool = True) -> list[int]:
    """After open assignments of ``tasks`` ended without a submission (expired, returned): queue the QA
    of each task that QA now waits for nobody on. Returns the ids of the tasks queued."""
    return [task.pk for task in {t.pk: t for t in tasks}.values() if queue_task_qa(task, on_commit=on_commit)]


def on_assignment_submitted(sender, assignment, **kwargs) -> None:
    """Receiver of ``tasks.signals.assignment_submitted`` (connected in TasksConfig.ready)."""
    assignment_submitted(assignment)
