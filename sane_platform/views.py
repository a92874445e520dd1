"""The landing page, the favicon and a health check for load balancers and compose healthchecks."""

from __future__ import annotations

from functools import lru_cache

from django.conf import settings
from django.contrib.staticfiles import finders
from django.contrib.staticfiles.storage import staticfiles_storage
from django.db import connection
from django.http import Http404, HttpResponse, JsonResponse
from django.shortcuts import render
from django.urls import reverse
from django.views.decorators.http import require_safe

import sane
from tasks.models import Assignment

DEMO_PROJECT = "Demo"  # what `make demo` (tasks/management/commands/demo_setup.py) loads


def demo_task_url(user) -> str | None:
    """The staff annotation link of the demo project's first staff assignment (the user's own first)."""
    rows = Assignment.objects.filter(task__scene__project__name=DEMO_PROJECT, user__isnull=False).order_by("pk")
    mine = rows.filter(user=user).first() if getattr(user, "is_authenticated", False) else None
    assignment = mine or rows.first()
    return reverse("tasks:annotate-staff", args=[assignment.pk]) if assignment else None


def home(request):
    return render(request, "sane/home.html", {"engine_version": sane.__version__,
                                              "demo_task_url": demo_task_url(request.user)})


@lru_cache(maxsize=1)
def _favicon() -> bytes:
    path = finders.find("sane/favicon.ico")
    if path:
        with open(path, "rb") as fh:
            return fh.read()
    with staticfiles_storage.open("sane/favicon.ico") as fh:  # collected static files only
        return fh.read()


@require_safe
def favicon(request):
    """/favicon.ico, which browsers ask for on every page: the icon of static/sane/."""
    try:
        body = _favicon()
    except OSError:
        raise Http404("no favicon") from None
    response = HttpResponse(body, content_type="image/x-icon")
    response["Cache-Control"] = "public, max-age=86400"
    return response


def healthz(request):
    """200 when the database answers; says which job mode is in force."""
    status = {"engine": sane.__version__, "jobs": "eager" if settings.CELERY_TASK_ALWAYS_EAGER else "broker"}
    try:
        with connection.cursor() as cursor:
            cursor.execute("SELECT 1")
        status["database"] = "ok"
        code = 200
    except Exception as exc:  # noqa: BLE001 - any database failure is a failed health check
        status["database"] = f"error: {exc.__class__.__name__}"
        code = 503
    return JsonResponse(status, status=code)
