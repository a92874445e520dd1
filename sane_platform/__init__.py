"""The Django project: settings, URLs and the Celery app. Wiring only."""

from sane_platform.celery import app as celery_app

__all__ = ["celery_app"]
