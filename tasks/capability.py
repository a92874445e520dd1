"""Capabilities: an assignment's token, signed, is the only key an outside annotator holds.

The work owns them because they grant access to the work; the crowd hands them out as links
(``workers.links``). A bad, tampered or stale value raises ``InvalidLink``, a PermissionDenied, so
Django and DRF answer 403. Nothing in a capability names a database id, so one annotator's link can
never be turned into another's.
"""

from __future__ import annotations

import os

from django.conf import settings
from django.core import signing
from django.core.exceptions import PermissionDenied

from tasks.models import Assignment

SALT = "sane.workers.assignment-link"  # unchanged since links were first sent: old links stay valid
DEFAULT_MAX_AGE_S = 30 * 86400


class InvalidLink(PermissionDenied):
    """The link is not one we signed, or it is too old."""


def max_age_s() -> int | None:
    """``CROWD_LINK_MAX_AGE_S`` from the settings, else the environment; 0 means no limit."""
    value = getattr(settings, "CROWD_LINK_MAX_AGE_S", None)
    if value is None:
        value = os.environ.get("CROWD_LINK_MAX_AGE_S", DEFAULT_MAX_AGE_S)
    value = int(value)
    return value if value > 0 else None


def sign_token(token: str) -> str:
    return signing.TimestampSigner(salt=SALT).sign(token)


def token_from_link(value: str, max_age: int | None = ...) -> str:
    """The assignment token inside a signed value; raises InvalidLink."""
    age = max_age_s() if max_age is ... else max_age
    try:
        return signing.TimestampSigner(salt=SALT).unsign(value, max_age=age)
    except signing.SignatureExpired as exc:
        raise InvalidLink("this assignment link has expired") from exc
    except signing.BadSignature as exc:
        raise InvalidLink("this is not a valid assignment link") from exc


def assignment_from_link(value: str, max_age: int | None = ...) -> Assignment:
    """The Assignment a signed value grants access to; raises InvalidLink (403) otherwise."""
    token = token_from_link(value, max_age)
    try:
        return Assignment.objects.select_related("task__scene__project", "annotator", "user").get(token=token)
    except Assignment.DoesNotExist as exc:
        raise InvalidLink("this assignment no longer exists") from exc
