"""The links a crowd worker is sent: the work's signed capability (``tasks.capability``) inside a URL.

``signed_assignment_link(assignment)`` is what a worker is sent to; the work verifies the value with
``assignment_from_link(value)`` (re-exported here for the crowd's pages).
"""

from __future__ import annotations

from django.urls import NoReverseMatch, reverse

from tasks.capability import InvalidLink, assignment_from_link, sign_token, token_from_link
from workers import conf

__all__ = ["InvalidLink", "assignment_from_link", "sign_token", "token_from_link", "annotation_path",
           "signed_assignment_link", "done_path", "mturk_submit_path"]

ANNOTATION_URL_NAME = "tasks:annotate"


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
