"""Capability links: an assignment's token, signed, is the only key a crowd worker holds.

``signed_assignment_link(assignment)`` is what a worker is sent to; the annotation side verifies the value
with ``assignment_from_link(value)`` (a bad, tampered or stale value raises ``InvalidLink``, a
PermissionDenied, so Django and DRF answer 403). Nothing in a link names a database id, so one worker's
link can never be turned into another's.
"""

from __future__ import annotations

from django.core import signing
from django.core.exceptions import PermissionDenied
from django.urls import NoReverseMatch, reverse

from workers import conf

SALT = "sane.workers.assignment-link"
ANNOTATION_URL_NAME = "tasks:annotate"


class InvalidLink(PermissionDenied):
    """The link is not one we signed, or it is too old."""


def sign_token(token: str) -> str:
    return signing.TimestampSigner(salt=SALT).sign(token)


def token_from_link(value: str, max_age: int | None = ...) -> str:
    """The assignment token inside a signed value; raises InvalidLink."""
    age = conf.link_max_age_s() if max_age is ... else max_age
    try:
        return signing.TimestampSigner(salt=SALT).unsign(value, max_age=age)
    except signing.SignatureExpired as exc:
        raise InvalidLink("this assignment link has expired") from exc
    except signing.BadSignature as exc:
        raise InvalidLink("this is not a valid assignment link") from exc


def assignment_from_link(value: str, max_age: int | None = ...):
    """The Assignment a signed value grants access to; raises InvalidLink (403) otherwise."""
    from tasks.models import Assignment

    token = token_from_link(value, max_age)
    try:
        return Assignment.objects.select_related("task__scene__project", "worker").get(token=token)
    except Assignment.DoesNotExist as exc:
        raise InvalidLink("this assignment no longer exists") from exc


def annotation_path(assignment) -> str:
    """The annotation page for the assignment (issue 8's ``tasks:annotate``), else our placeholder page."""
    signed = sign_token(assignment.token)
    try:
        return reverse(ANNOTATION_URL_NAME, args=[signed])
    except NoReverseMatch:
        return reverse("workers:assignment", args=[signed])


def signed_assignment_link(assignment, absolute: bool = False) -> str:
    path = annotation_path(assignment)
    return conf.site_url() + path if absolute else path


def done_path(assignment) -> str:
    return reverse("workers:done", args=[sign_token(assignment.token)])


def mturk_submit_path(assignment) -> str:
    return reverse("workers:mturk_submit", args=[sign_token(assignment.token)])
