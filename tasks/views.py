"""The annotation pages: a crowd worker's capability link, or a staff member's login.

Both render the same tool (templates/annotate/tool.html, static/annotate/); the page hands the
browser only what it needs to call the API: the assignment id and, for a worker, the signed link
value it sends back as its capability.
"""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.views import redirect_to_login
from django.core.exceptions import PermissionDenied
from django.middleware.csrf import get_token
from django.shortcuts import get_object_or_404, render
from django.urls import reverse

from tasks import signals
from tasks.actions import annotation as act
from tasks.api.permissions import HEADER, assignment_for_link
from tasks.models import Assignment


def annotate(request, signed: str):
    """A crowd worker's page: the link itself is the key to exactly one assignment."""
    try:
        assignment = assignment_for_link(signed)
    except PermissionDenied as exc:
        return render(request, "annotate/refused.html", {"reason": str(exc) or "this link is not valid"}, status=403)
    if assignment.annotator_id and assignment.annotator.blocked:
        return render(request, "annotate/refused.html", {"reason": "this worker account is blocked"}, status=403)
    return _tool_page(request, assignment, capability=signed)


def annotate_staff(request, pk: int):
    """A staff member (or the assignment's own user) opens an assignment by its id. Signed out, the
    visitor goes to the sign-in page, which says why (a crowd worker who has this link was given the
    wrong one: theirs is the start link)."""
    if not request.user.is_authenticated:
        messages.info(request, f"This is the staff link of assignment {pk}: staff must sign in to open it. "
                               "Crowd workers: open the start link you were given instead.")
        return redirect_to_login(request.get_full_path(), reverse("admin:login"))
    assignment = get_object_or_404(Assignment.objects.select_related("task__scene__project"), pk=pk)
    if not (request.user.is_staff or assignment.user_id == request.user.pk):
        return render(request, "annotate/refused.html", {"reason": "this assignment belongs to someone else"},
                      status=403)
    return _tool_page(request, assignment, capability=None)


def _tool_page(request, assignment: Assignment, capability: str | None):
    config = {
        "assignment": assignment.pk,
        "api": reverse("tasks:api-assignment", args=[assignment.pk]),
        "capability": capability or "",
        "capabilityHeader": HEADER,
        "csrfToken": "" if capability else get_token(request),
        "scene": assignment.task.scene.name,
        "frameStart": assignment.task.frame_start,
        "frameEnd": assignment.task.frame_end,
        "features": act.tool_features(assignment),
    }
    response = render(request, "annotate/tool.html", {"config": config, "assignment": assignment})
    # the URL carries the capability: no Referer to other sites, no cached copy
    response["Referrer-Policy"] = "same-origin"
    response["Cache-Control"] = "no-store"
    signals.annotation_page.send(sender=Assignment, response=response, assignment=assignment)
    return response
