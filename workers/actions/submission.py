"""The hook the annotation submit action calls once an assignment is submitted (saved on our side first).

``on_assignment_submitted(assignment)`` returns what the page does next:

- built-in: ``{"backend": "builtin", "completion_code": "...", "next_url": <completion code page>,
  "redirect_url": <the marketplace's completion URL with the code, or None>}``
- MTurk: ``{"backend": "mturk", "post_to": "https://www.mturk.com/mturk/externalSubmit",
  "fields": {"assignmentId": "...", "sane_saved": "1"},
  "next_url": <our page that posts that form inside MTurk's frame>}``
  (MTurk needs one field besides assignmentId in the posted form)
- Prolific: ``{"backend": "prolific", "completion_code": <the study's code>, "next_url": <our done page>,
  "redirect_url": "https://app.prolific.com/submissions/complete?cc=<code>"}`` (PROLIFIC_COMPLETION_URL)
- staff assignments (no crowd row): ``{"backend": None, "next_url": None}``.

Calling it again returns the same answer (the code is made once).
"""

from __future__ import annotations

import secrets

from django.db import transaction
from django.utils import timezone

from tasks.models import Assignment
from workers import conf, links
from workers.errors import CrowdError
from workers.models import CrowdAssignment, CrowdPolicy, Worker

SUBMITTED = (Assignment.Status.SUBMITTED, Assignment.Status.APPROVED, Assignment.Status.REJECTED)
_CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"  # no 0/O, 1/I: codes are typed by hand


def new_completion_code() -> str:
    raw = "".join(secrets.choice(_CODE_ALPHABET) for _ in range(10))
    return f"{raw[:5]}-{raw[5:]}"


def on_assignment_submitted(assignment: Assignment) -> dict:
    """Record the crowd side of a submission and say where the worker goes next."""
    assignment.refresh_from_db(fields=["status", "submitted_at"])
    if assignment.status not in SUBMITTED:
        raise CrowdError(f"assignment {assignment.pk} is {assignment.status}, not submitted: mark it submitted first")
    with transaction.atomic():
        crowd = CrowdAssignment.objects.select_for_update(of=("self",)).select_related("publication") \
            .filter(assignment=assignment).first()
        if crowd is None:
            return {"backend": None, "next_url": None}
        changed = []
        if crowd.submitted_at is None:
            crowd.submitted_at = assignment.submitted_at or timezone.now()
            changed.append("submitted_at")
        backend = crowd.publication.backend
        policy = CrowdPolicy.for_project(assignment.task.scene.project)
        if backend == "builtin" and not crowd.completion_code:
            crowd.completion_code = policy.completion_code or new_completion_code()
            changed.append("completion_code")
        if changed:
            crowd.save(update_fields=changed)
        if assignment.annotator_id:
            Worker.objects.filter(annotator_id=assignment.annotator_id).update(last_seen_at=timezone.now())
    if backend == "prolific":
        from workers.backends.prolific import completion_code

        code = crowd.completion_code or completion_code(crowd.publication.request_token)
        if not crowd.completion_code:
            CrowdAssignment.objects.filter(pk=crowd.pk).update(completion_code=code)
        return {"backend": "prolific", "completion_code": code, "next_url": links.done_path(assignment),
                "redirect_url": conf.prolific_completion_url().replace("{code}", code)}
    if backend == "mturk":
        return {"backend": "mturk", "post_to": crowd.submit_to.rstrip("/") + "/mturk/externalSubmit",
                "fields": {"assignmentId": crowd.external_id, "sane_saved": "1"},
                "next_url": links.mturk_submit_path(assignment)}
    redirect = policy.completion_redirect_url.replace("{code}", crowd.completion_code) \
        if policy.completion_redirect_url else None
    return {"backend": backend, "completion_code": crowd.completion_code, "next_url": links.done_path(assignment),
            "redirect_url": redirect}
