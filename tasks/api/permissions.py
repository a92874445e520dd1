"""Who may use an assignment: a crowd worker by its signed capability, staff (or its own user) by login.

The browser sends the capability (the signed value of the worker's link, ``tasks.capability``) in the
``X-Sane-Capability`` header; it grants exactly one assignment. Staff use their session (with CSRF).
Headers rather than cookies keep the tool working inside a marketplace's iframe, where third-party
cookies are often blocked.
"""

from __future__ import annotations

from dataclasses import dataclass

from django.contrib.auth.models import AnonymousUser
from django.core.exceptions import PermissionDenied as DjangoPermissionDenied
from drf_spectacular.extensions import OpenApiAuthenticationExtension
from rest_framework import authentication, exceptions, permissions

from tasks.capability import assignment_from_link
from tasks.models import Assignment

HEADER = "X-Sane-Capability"


@dataclass
class Capability:
    """What a valid link grants: one assignment."""

    assignment: Assignment
    signed: str


def assignment_for_link(signed: str) -> Assignment:
    """The assignment a signed link value grants; Django's PermissionDenied when it is not valid."""
    return assignment_from_link(signed)


class CapabilityAuthentication(authentication.BaseAuthentication):
    def authenticate(self, request):
        signed = request.headers.get(HEADER)
        if not signed:
            return None
        try:
            assignment = assignment_for_link(signed)
        except DjangoPermissionDenied as exc:
            raise exceptions.AuthenticationFailed(str(exc) or "this link is not valid") from None
        return AnonymousUser(), Capability(assignment, signed)

    def authenticate_header(self, request):
        return "Capability"


class CapabilitySchema(OpenApiAuthenticationExtension):
    """Names the capability header in the OpenAPI schema."""

    target_class = "tasks.api.permissions.CapabilityAuthentication"
    name = "capability"

    def get_security_definition(self, auto_schema):
        return {"type": "apiKey", "in": "header", "name": HEADER,
                "description": "the signed value of the worker's assignment link"}


class AssignmentAccess(permissions.BasePermission):
    """A capability or a logged-in user; which assignment is checked by ``assignment_for``."""

    message = "Open the tool from your assignment link, or log in."

    def has_permission(self, request, view):
        return isinstance(request.auth, Capability) or bool(request.user and request.user.is_authenticated)


def assignment_for(request, pk: int) -> Assignment:
    """The assignment ``pk`` if this request may use it; raises DRF's 403/404 otherwise."""
    query = Assignment.objects.select_related("task__scene__project", "annotator", "user")
    if isinstance(request.auth, Capability):
        if request.auth.assignment.pk != int(pk):
            raise exceptions.PermissionDenied("This link gives access to its own assignment only.")
        assignment = request.auth.assignment  # loaded by the authentication, with the same relations
        if assignment.annotator_id and assignment.annotator.blocked:
            raise exceptions.PermissionDenied("This worker account is blocked.")
        return assignment
    user = request.user
    if not (user and user.is_authenticated):
        raise exceptions.NotAuthenticated()
    assignment = query.filter(pk=pk).first()
    if assignment is None:
        raise exceptions.NotFound("No such assignment.")
    if user.is_staff or assignment.user_id == user.pk:
        return assignment
    raise exceptions.PermissionDenied("This assignment belongs to someone else.")


def is_worker_request(request) -> bool:
    return isinstance(request.auth, Capability)
