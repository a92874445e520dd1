"""The landing page and a health check for load balancers and compose healthchecks."""

from __future__ import annotations

from django.conf import settings
from django.db import connection
from django.http import JsonResponse
from django.shortcuts import render

import sane


def home(request):
    return render(request, "sane/home.html", {"engine_version": sane.__version__})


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
