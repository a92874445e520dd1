"""Celery jobs of the annotation app. Each is small, idempotent and keyed (see tasks.actions.precompute)."""

from __future__ import annotations

import platform

from celery import chord, shared_task

import sane
from tasks.actions import precompute
from tasks.models import Scene
from tasks.qa_jobs import qa_sweep, run_task_qa_job

# Celery looks for jobs in each app's ``jobs`` module: naming the QA jobs here registers them.
__all__ = ["health_check", "precompute_frame", "precompute_tracks", "precompute_failed", "start_precompute",
           "qa_sweep", "run_task_qa_job"]


@shared_task(name="tasks.health_check")
def health_check(key: str) -> dict:
    """Answers with the worker's identity; used to prove a worker runs jobs and stores results."""
    return {"key": key, "engine": sane.__version__, "host": platform.node()}


@shared_task(name="tasks.precompute_frame")
def precompute_frame(frame_id: int, version: str) -> dict:
    return precompute.precompute_frame(frame_id, version)


@shared_task(name="tasks.precompute_tracks")
def precompute_tracks(_frame_results, scene_id: int, version: str) -> dict:
    return precompute.precompute_tracks(scene_id, version)


@shared_task(name="tasks.precompute_failed")
def precompute_failed(request, exc, traceback, scene_id: int) -> None:
    """Error callback of the chord: the scene shows what went wrong."""
    precompute.mark_scene(scene_id, Scene.Status.FAILED, f"{exc.__class__.__name__}: {exc}")


def start_precompute(scene):
    """Fan out one job per frame, then link tracks once all frames are done (a chord)."""
    version = precompute.model_version()
    precompute.reset_progress(scene)
    frame_ids = list(scene.frames.order_by("index").values_list("pk", flat=True))
    header = [precompute_frame.si(fid, version) for fid in frame_ids]
    body = precompute_tracks.s(scene.pk, version)
    return chord(header)(body.on_error(precompute_failed.s(scene_id=scene.pk)))

