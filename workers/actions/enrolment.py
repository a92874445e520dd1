"""A visitor becomes a worker with an assignment: built-in start links, MTurk's accepted HIT, Prolific's study.

Limits are checked under a lock on the publication row, so two visitors cannot both take the last slot
(nor the same slot of the project's experiment: the assignment's tool configuration comes from
``tasks.actions.experiments.configuration_for`` under the same lock).
"""

from __future__ import annotations

import re
import secrets
from urllib.parse import urlsplit

from django.db import IntegrityError, transaction
from django.db.models import Q
from django.utils import timezone

from tasks.actions.experiments import configuration_for
from tasks.models import Assignment
from workers import conf
from workers.errors import Refused
from workers.models import CrowdAssignment, CrowdPolicy, Publication, QualificationResult, Worker

# assignments that hold one of a task's slots (an expired or rejected one frees it)
HOLDS_SLOT = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS, Assignment.Status.SUBMITTED,
              Assignment.Status.APPROVED)


def new_builtin_worker(external_id: str = "", display_name: str = "") -> Worker:
    """A built-in worker: the marketplace's participant id when there is one, else a fresh random id."""
    return Worker.objects.create(backend="builtin", external_id=external_id or f"anon-{secrets.token_hex(8)}",
                                 display_name=display_name[:200])


def _open_publication(publication: Publication, backend: str) -> Publication:
    pub = Publication.objects.select_for_update(of=("self",)).select_related("task__scene__project") \
        .get(pk=publication.pk)
    if pub.backend != backend:
        raise Refused("this link belongs to another crowd backend")
    if pub.status != Publication.Status.PUBLISHED or (pub.expires_at and pub.expires_at <= timezone.now()):
        raise Refused("this task is no longer offered")
    return pub


def _check_worker(worker: Worker, pub: Publication, policy: CrowdPolicy) -> None:
    if worker.blocked:
        raise Refused("this worker account may not take tasks")
    project = pub.task.scene.project
    taken = Assignment.objects.filter(annotator_id=worker.annotator_id, task__scene__project=project,
                                      status__in=HOLDS_SLOT).count()
    if taken >= policy.max_assignments_per_worker:
        raise Refused(f"you have reached the limit of {policy.max_assignments_per_worker} assignments in this project")
    if policy.required_qualification and not QualificationResult.objects.filter(
            Q(project=project) | Q(project=None), worker=worker, name=policy.required_qualification,
            passed=True).exists():
        raise Refused(f"this task needs the qualification {policy.required_qualification!r}")


def _check_slot(pub: Publication) -> None:
    held = Assignment.objects.filter(task=pub.task, crowd__publication=pub, status__in=HOLDS_SLOT).count()
    if held >= pub.max_assignments:
        raise Refused("all assignments of this task are taken")


def _touch(worker: Worker) -> None:
    Worker.objects.filter(pk=worker.pk).update(last_seen_at=timezone.now())


@transaction.atomic
def start_builtin(publication: Publication, worker: Worker) -> Assignment:
    """The worker's assignment on this task: resumed when it exists, else created within the limits."""
    pub = _open_publication(publication, "builtin")
    if worker.blocked:
        raise Refused("this worker account may not take tasks")
    mine = Assignment.objects.filter(task=pub.task, annotator_id=worker.annotator_id) \
        .exclude(status=Assignment.Status.EXPIRED).order_by("-created_at").first()
    if mine is not None:
        _touch(worker)
        return mine
    policy = CrowdPolicy.for_project(pub.task.scene.project)
    _check_worker(worker, pub, policy)
    _check_slot(pub)
    assignment = Assignment.objects.create(task=pub.task, annotator=worker.annotator,
                                           tool_config=configuration_for(pub.task, annotator=worker.annotator))
    CrowdAssignment.objects.create(assignment=assignment, publication=pub, external_id=f"b-{secrets.token_hex(8)}")
    _touch(worker)
    return assignment


def valid_submit_to(url: str) -> str:
    """turkSubmitTo, only when it is one of MTurk's own sites (never an address a visitor chose)."""
    parts = urlsplit(url or "")
    origin = f"{parts.scheme}://{parts.netloc}".lower()
    if origin not in [o.lower().rstrip("/") for o in conf.mturk_submit_origins()] or parts.path not in ("", "/"):
        raise Refused(f"turkSubmitTo {url!r} is not an MTurk site")
    return origin


def accept_mturk(publication: Publication, assignment_id: str, worker_id: str, hit_id: str,
                 submit_to: str) -> Assignment:
    """MTurk says this worker accepted the HIT: their assignment, created once per AssignmentId."""
    if not assignment_id or not worker_id:
        raise Refused("MTurk did not say which worker and assignment this is")
    submit_origin = valid_submit_to(submit_to)
    try:
        with transaction.atomic():
            return _accept_mturk(publication, assignment_id, worker_id, hit_id, submit_origin)
    except IntegrityError:  # a concurrent first load of the same assignment: the other one won
        with transaction.atomic():
            return _accept_mturk(publication, assignment_id, worker_id, hit_id, submit_origin)


def _accept_mturk(publication, assignment_id, worker_id, hit_id, submit_origin) -> Assignment:
    pub = _open_publication(publication, "mturk")
    if hit_id and pub.external_id and hit_id != pub.external_id:
        raise Refused("this page does not belong to that HIT")
    worker, _ = Worker.objects.get_or_create(backend="mturk", external_id=worker_id)
    if worker.blocked:
        raise Refused("this worker account may not take tasks")
    existing = CrowdAssignment.objects.select_related("assignment").filter(publication=pub,
                                                                           external_id=assignment_id).first()
    if existing is not None:
        if existing.assignment.annotator_id != worker.annotator_id:
            raise Refused("this assignment belongs to another worker")
        _touch(worker)
        return existing.assignment
    policy = CrowdPolicy.for_project(pub.task.scene.project)
    # a worker who returned the HIT and accepted it again gets a new AssignmentId: the old one is void
    Assignment.objects.filter(task=pub.task, annotator_id=worker.annotator_id, crowd__publication=pub,
                              status__in=[Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS]) \
        .update(status=Assignment.Status.EXPIRED)
    _check_worker(worker, pub, policy)
    assignment = Assignment.objects.create(task=pub.task, annotator=worker.annotator,
                                           tool_config=configuration_for(pub.task, annotator=worker.annotator))
    CrowdAssignment.objects.create(assignment=assignment, publication=pub, external_id=assignment_id,
                                   submit_to=submit_origin, remote_status="Accepted")
    _touch(worker)
    return assignment


_PROLIFIC_ID = re.compile(r"^[A-Za-z0-9]{1,64}$")


def accept_prolific(publication: Publication, participant_id: str, study_id: str, session_id: str) -> Assignment:
    """A participant came from the Prolific study: their one assignment, whatever they reload or retry.

    Prolific's ids are required (a visitor without them is refused and gets nothing). The session id is the
    submission's id at Prolific. A participant who comes back with the same session resumes; one who returned
    the study on Prolific and took it again (a new session) keeps the same assignment, rebound to the new
    submission, unless their work was already submitted here: then they are told so and get no second one."""
    ids = {"PROLIFIC_PID": participant_id, "STUDY_ID": study_id, "SESSION_ID": session_id}
    missing = [k for k, v in ids.items() if not v]
    if missing:
        raise Refused("this page must be opened from the Prolific study: the link lacks " + ", ".join(missing)
                      + " (open the study again on app.prolific.com)")
    bad = [k for k, v in ids.items() if not _PROLIFIC_ID.match(v)]
    if bad:
        raise Refused("these Prolific ids are not valid: " + ", ".join(bad))
    try:
        with transaction.atomic():
            return _accept_prolific(publication, participant_id, study_id, session_id)
    except IntegrityError:  # two first loads at once: the other one won
        with transaction.atomic():
            return _accept_prolific(publication, participant_id, study_id, session_id)


def _accept_prolific(publication, participant_id, study_id, session_id) -> Assignment:
    pub = Publication.objects.select_for_update(of=("self",)).select_related("task__scene__project") \
        .get(pk=publication.pk)
    if pub.backend != "prolific":
        raise Refused("this link belongs to another crowd backend")
    if pub.external_id and study_id != pub.external_id:
        raise Refused("this page does not belong to that Prolific study")
    worker, _ = Worker.objects.get_or_create(backend="prolific", external_id=participant_id)
    if worker.blocked:
        raise Refused("this worker account may not take tasks")
    same = CrowdAssignment.objects.select_related("assignment").filter(publication=pub, external_id=session_id).first()
    if same is not None:
        if same.assignment.annotator_id != worker.annotator_id:
            raise Refused("this Prolific session belongs to another participant")
        _touch(worker)
        return same.assignment
    earlier = CrowdAssignment.objects.select_related("assignment").filter(
        publication=pub, assignment__annotator_id=worker.annotator_id).exclude(
        assignment__status=Assignment.Status.EXPIRED).order_by("-created_at").first()
    if earlier is not None:
        if earlier.assignment.status not in (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS):
            raise Refused("you have already done this study (your work was submitted): it cannot be taken twice")
        CrowdAssignment.objects.filter(pk=earlier.pk).update(external_id=session_id, remote_status="ACTIVE")
        _touch(worker)
        return earlier.assignment
    if pub.status != Publication.Status.PUBLISHED or (pub.expires_at and pub.expires_at <= timezone.now()):
        raise Refused("this task is no longer offered")
    policy = CrowdPolicy.for_project(pub.task.scene.project)
    _check_worker(worker, pub, policy)
    _check_slot(pub)
    assignment = Assignment.objects.create(task=pub.task, annotator=worker.annotator,
                                           tool_config=configuration_for(pub.task, annotator=worker.annotator))
    CrowdAssignment.objects.create(assignment=assignment, publication=pub, external_id=session_id,
                                   remote_status="ACTIVE")
    _touch(worker)
    return assignment
