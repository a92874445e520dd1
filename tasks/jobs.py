"""Celery jobs of the annotation app. Each is small, idempotent and keyed."""

from __future__ import annotations

import platform

from celery import shared_task

import sane


@shared_task(name="tasks.health_check")
def health_check(key: str) -> dict:
    """Answers with the worker's identity; used to prove a worker runs jobs and stores results."""
    return {"key": key, "engine": sane.__version__, "host": platform.node()}
