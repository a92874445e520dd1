"""Experiments: which tool configuration a new assignment gets, so a project's design stays balanced.

A project's ``Experiment`` names configurations C = [c0 .. c(n-1)] and how many assignments of each
task each one gets (``assignments_per_configuration``, m). Every task then wants n x m assignments,
and ``configuration_for`` lays them out as a Latin square:

- k: the worker's order of arrival in the project (0 for the first person who had an assignment
  there, by their first assignment; a newcomer is the next one);
- j: the task's position among the project's tasks (by creation, so it never changes);
- the worker meets the configurations in the order C rotated by (k + j) mod n, and gets the first
  one that still has a free slot on this task (fewer than m assignments holding one) and that this
  worker has not had on this task yet.

With as many workers as slots, each task gets each configuration m times and each worker meets
each configuration equally often over n consecutive tasks, in an order that rotates from worker to
worker: learning effects and scene difficulty fall on every configuration alike. When every slot is
taken (a staff member looking in, a task over-booked) the worker gets the first configuration of the
rotation not yet had on the task (else the rotation's first). Without an active experiment every
assignment gets ``DEFAULT_CONFIGURATION`` (full).

The crowd (``workers.actions.enrolment``, ``workers.actions.sync``), the admin and ``demo_setup``
create assignments with ``tool_config=configuration_for(...)``; the crowd's HITs offer
``assignments_wanted(task)`` assignments. Callers hold the task's publication (or task) lock where two
workers could arrive at once, so two of them cannot take the same slot.
"""

from __future__ import annotations

from django.contrib.auth.models import AbstractBaseUser
from django.db.models import Min

from tasks.configurations import DEFAULT_CONFIGURATION, configuration_name
from tasks.models import AnnotationTask, Annotator, Assignment, Experiment, Project

# assignments that hold one of a task's slots (an expired or rejected one frees it for someone else)
HOLDS_SLOT = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS, Assignment.Status.SUBMITTED,
              Assignment.Status.APPROVED)


def active_experiment(project: Project) -> Experiment | None:
    row = Experiment.objects.filter(project=project).first()
    return row if row is not None and row.active and row.configurations else None


def assignments_wanted(task: AnnotationTask) -> int:
    """How many assignments the task wants: configurations x assignments per configuration under an
    active experiment, else the task's own number (or the project's)."""
    experiment = active_experiment(task.scene.project)
    if experiment is not None:
        return experiment.assignments_wanted
    return int(task.assignments_wanted or task.scene.project.assignments_per_task)


def _person(annotator, user) -> dict:
    """The lookup naming one person's assignments (a crowd annotator, else a staff user)."""
    annotator_id = annotator.pk if isinstance(annotator, Annotator) else annotator
    user_id = user.pk if isinstance(user, AbstractBaseUser) else user
    if annotator_id:
        return {"annotator_id": annotator_id}
    if user_id:
        return {"user_id": user_id, "annotator_id": None}
    return {}


def arrival_index(project: Project, annotator=None, user=None) -> int:
    """k: the person's order of arrival in the project (by their first assignment there); a person
    without one yet comes after everyone who has one."""
    firsts = (Assignment.objects.filter(task__scene__project=project).values("annotator_id", "user_id")
              .annotate(first=Min("pk")).order_by("first"))
    who = _person(annotator, user)
    key = (who.get("annotator_id"), who.get("user_id") if not who.get("annotator_id") else None)
    people = []
    for row in firsts:
        person = (row["annotator_id"], None if row["annotator_id"] else row["user_id"])
        if person not in people:
            people.append(person)
    return people.index(key) if key in people else len(people)


def task_position(task: AnnotationTask) -> int:
    """j: the task's position among its project's tasks, in the order they were created."""
    return AnnotationTask.objects.filter(scene__project_id=task.scene.project_id, pk__lt=task.pk).count()


def rotation(configurations: list[str], k: int, j: int) -> list[str]:
    """The configurations rotated by (k + j) mod n: the order worker k meets them on task j."""
    n = len(configurations)
    r = (k + j) % n
    return list(configurations[r:]) + list(configurations[:r])


def configuration_for(task: AnnotationTask, annotator=None, user=None) -> str:
    """The tool configuration of a new assignment of ``task`` for this worker (an Annotator or its id)
    or staff user: the Latin square's pick under the project's active experiment, else the default."""
    project = task.scene.project
    experiment = active_experiment(project)
    if experiment is None:
        return DEFAULT_CONFIGURATION
    order = rotation(experiment.configurations, arrival_index(project, annotator, user), task_position(task))
    held: dict[str, int] = {}
    for value in task.assignments.filter(status__in=HOLDS_SLOT).values_list("tool_config", flat=True):
        name = configuration_name(value)
        held[name] = held.get(name, 0) + 1
    who = _person(annotator, user)
    had = {configuration_name(v) for v in task.assignments.filter(**who).values_list("tool_config", flat=True)} \
        if who else set()
    for name in order:
        if name not in had and held.get(name, 0) < experiment.assignments_per_configuration:
            return name
    return next((name for name in order if name not in had), order[0])


def apply_to_tasks(project: Project) -> int:
    """After the experiment changed: the project's draft tasks want its number of assignments
    (published ones keep what their HITs offer). Returns the tasks changed."""
    experiment = active_experiment(project)
    wanted = experiment.assignments_wanted if experiment else project.assignments_per_task
    return AnnotationTask.objects.filter(scene__project=project, status=AnnotationTask.Status.DRAFT) \
        .exclude(assignments_wanted=wanted).update(assignments_wanted=wanted)
