"""Crowd pages: the built-in start link, the completion code page, MTurk's external question page.

Thin: identity and limits are in ``workers.actions.enrolment``; links in ``workers.links``. No page shows
anything but the worker's own assignment, and no page shows any box (references never leave the server).
MTurk pages may be framed by MTurk's worker sites only; every other page by nobody.
"""

from __future__ import annotations

import re

from django.db import IntegrityError
from django.http import HttpResponseRedirect, JsonResponse
from django.shortcuts import get_object_or_404, render
from django.views.decorators.clickjacking import xframe_options_exempt
from django.views.decorators.csrf import csrf_exempt
from django.views.decorators.http import require_GET, require_http_methods, require_POST

from tasks.models import Assignment
from workers import links
from workers.actions.enrolment import accept_mturk, accept_prolific, new_builtin_worker, start_builtin
from workers.actions.submission import SUBMITTED, on_assignment_submitted
from workers.errors import Refused
from workers.framing import allow_mturk_frame, deny_frame, frame_for_assignment
from workers.models import CrowdPolicy, Publication, Worker

SESSION_KEY = "sane_crowd_worker"
PID_PARAMS = ("PROLIFIC_PID", "participant", "pid", "worker")
_PID = re.compile(r"^[A-Za-z0-9_.@-]{1,100}$")
NOT_AVAILABLE = "ASSIGNMENT_ID_NOT_AVAILABLE"


def _offer(pub: Publication) -> dict:
    """What a worker may know about a task before and while doing it: no boxes, no other workers."""
    task = pub.task
    policy = CrowdPolicy.for_project(task.scene.project)
    return {"title": policy.effective_title(), "description": policy.effective_description(),
            "frames": task.frame_end - task.frame_start + 1, "reward": f"${pub.reward_cents / 100:.2f}",
            "minutes": max(1, pub.assignment_duration_s // 60)}


def _refused(request, exc: Refused, status: int = 403, framed: bool = False):
    response = render(request, "workers/refused.html", {"reason": exc.message}, status=status)
    return allow_mturk_frame(response) if framed else deny_frame(response)


def _participant_id(request) -> str:
    for name in PID_PARAMS:
        value = (request.POST.get(name) or request.GET.get(name) or "").strip()
        if value:
            if not _PID.match(value):
                raise Refused("that participant id is not valid")
            return value
    return ""


def _session_worker(request, pid: str) -> Worker:
    """The browser's own built-in worker; a participant id is only ever claimed by the browser that first used it."""
    known = Worker.objects.filter(pk=request.session.get(SESSION_KEY), backend="builtin").first()
    if pid:
        owner = Worker.objects.filter(backend="builtin", external_id=pid).first()
        if owner is not None:
            if known is None or known.pk != owner.pk:
                raise Refused("this participant id has already started from another browser")
            return owner
        try:
            worker = new_builtin_worker(pid)
        except IntegrityError as exc:
            raise Refused("this participant id has already started from another browser") from exc
    elif known is not None:
        return known
    else:
        worker = new_builtin_worker()
    request.session[SESSION_KEY] = worker.pk
    return worker


def _next_page(assignment: Assignment) -> str:
    if assignment.status in SUBMITTED:
        return links.done_path(assignment)
    return links.signed_assignment_link(assignment)


@require_http_methods(["GET", "POST"])
def start(request, slug):
    """The built-in start link: a page with a Start button; starting makes (or resumes) your assignment."""
    pub = get_object_or_404(Publication.objects.select_related("task__scene__project"), slug=slug, backend="builtin")
    try:
        pid = _participant_id(request)
    except Refused as exc:
        return _refused(request, exc, status=400)
    if request.method == "GET":
        offered = pub.status == Publication.Status.PUBLISHED
        response = render(request, "workers/start.html", {"offer": _offer(pub), "pid": pid, "offered": offered})
        return deny_frame(response)
    try:
        worker = _session_worker(request, pid)
        assignment = start_builtin(pub, worker)
    except Refused as exc:
        return _refused(request, exc, status=409 if "taken" in exc.message else 403)
    return deny_frame(HttpResponseRedirect(_next_page(assignment)))


@require_GET
def assignment_page(request, signed):
    """Stand-in for the annotation page while that page does not exist: your assignment, nothing else."""
    assignment = links.assignment_from_link(signed)
    pub = getattr(getattr(assignment, "crowd", None), "publication", None)
    context = {"assignment": assignment, "scene": assignment.task.scene.name,
               "frame_start": assignment.task.frame_start, "frame_end": assignment.task.frame_end,
               "offer": _offer(pub) if pub else None}
    response = render(request, "workers/assignment.html", context)
    return frame_for_assignment(response, assignment) if pub else deny_frame(response)


@require_GET
def done(request, signed):
    """The completion code, once the assignment is submitted."""
    assignment = links.assignment_from_link(signed)
    if assignment.status not in SUBMITTED:
        response = render(request, "workers/done.html", {"submitted": False,
                                                        "back": links.signed_assignment_link(assignment)}, status=409)
        return deny_frame(response)
    result = on_assignment_submitted(assignment)  # idempotent: the code made at submission
    if result.get("backend") == "mturk":
        return allow_mturk_frame(HttpResponseRedirect(links.mturk_submit_path(assignment)))
    if result.get("backend") == "prolific":  # back to Prolific with the study's completion code
        return deny_frame(HttpResponseRedirect(result["redirect_url"]))
    response = render(request, "workers/done.html", {"submitted": True, "code": result.get("completion_code"),
                                                    "redirect_url": result.get("redirect_url")})
    return deny_frame(response)


@xframe_options_exempt
@require_GET
def mturk(request, slug):
    """MTurk's ExternalQuestion page: a read-only preview before accepting, the worker's assignment after."""
    pub = get_object_or_404(Publication.objects.select_related("task__scene__project"), slug=slug, backend="mturk")
    assignment_id = request.GET.get("assignmentId", "")
    if not assignment_id or assignment_id == NOT_AVAILABLE:
        return allow_mturk_frame(render(request, "workers/mturk_preview.html", {"offer": _offer(pub)}))
    try:
        assignment = accept_mturk(pub, assignment_id, request.GET.get("workerId", ""), request.GET.get("hitId", ""),
                                  request.GET.get("turkSubmitTo", ""))
    except Refused as exc:
        return _refused(request, exc, framed=True)
    target = links.mturk_submit_path(assignment) if assignment.status in SUBMITTED \
        else links.signed_assignment_link(assignment)
    return allow_mturk_frame(HttpResponseRedirect(target))


@xframe_options_exempt
@require_GET
def mturk_submit(request, signed):
    """After our API saved the work: post the assignment to MTurk (turkSubmitTo/mturk/externalSubmit)."""
    assignment = links.assignment_from_link(signed)
    if assignment.status not in SUBMITTED:
        response = render(request, "workers/done.html", {"submitted": False,
                                                        "back": links.signed_assignment_link(assignment)}, status=409)
        return allow_mturk_frame(response)
    result = on_assignment_submitted(assignment)
    if result.get("backend") != "mturk":
        return deny_frame(HttpResponseRedirect(links.done_path(assignment)))
    response = render(request, "workers/mturk_submit.html", {"post_to": result["post_to"],
                                                             "fields": result["fields"].items()})
    return allow_mturk_frame(response)


@require_GET
def prolific(request, slug):
    """The study URL Prolific opens: PROLIFIC_PID, STUDY_ID and SESSION_ID in the query; the tool after that."""
    pub = get_object_or_404(Publication.objects.select_related("task__scene__project"), slug=slug,
                            backend="prolific")
    ids = [(request.GET.get(k) or "").strip() for k in ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")]
    try:
        assignment = accept_prolific(pub, *ids)
    except Refused as exc:
        return _refused(request, exc, status=400 if "lacks" in exc.message or "not valid" in exc.message else 403)
    return deny_frame(HttpResponseRedirect(_next_page(assignment)))


@csrf_exempt
@require_POST
def prolific_hook(request):
    """Prolific's webhooks: the signature checked, then the study they name is synced (a keyed, idempotent job).

    The payload only says which study or submission changed; what changed is read back from Prolific's API by
    the sync, so a forged or replayed event could at most cause a harmless extra sync, and none passes the
    signature check (X-Prolific-Request-Signature: base64 HMAC-SHA256 of timestamp + body)."""
    from celery.result import EagerResult

    from workers import jobs
    from workers.actions.webhooks import read_prolific_hook
    from workers.errors import CrowdError

    try:
        payload, pub = read_prolific_hook(request.body, request.headers.get("X-Prolific-Request-Signature", ""),
                                          request.headers.get("X-Prolific-Request-Timestamp", ""))
    except Refused as exc:
        return JsonResponse({"error": exc.message}, status=403 if exc.code == "signature" else 400)
    answer = {"event": payload.get("event_type", ""), "publication": pub.pk if pub else None, "synced": False}
    if pub is None:
        return JsonResponse(answer)
    try:
        result = jobs.sync_publication.delay(pub.pk)  # keyed by the publication; with no broker it runs here
    except CrowdError as exc:  # the sync failed (Prolific down...): 503, and Prolific sends the hook again
        return JsonResponse({**answer, "error": exc.message}, status=503)
    summary = result.result if isinstance(result, EagerResult) else None
    return JsonResponse({**answer, "synced": True, "summary": summary or {}})
