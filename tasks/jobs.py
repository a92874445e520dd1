"""Celery jobs of the annotation app. Each is small, idempotent and keyed (see tasks.actions.precompute)."""

from __future__ import annotations

import platform

from celery import chord, shared_task

import sane


@shared_task(name="tasks.health_check")
def health_check(key: str) -> dict:
    """Answers with the worker's identity; used to prove a worker runs jobs and stores results."""
    return {"key": key, "engine": sane.__version__, "host": platform.node()}


@shared_task(name="tasks.precompute_frame")
def precompute_frame(frame_id: int, version: str) -> dict:
    from tasks.actions import precompute

    return precompute.precompute_frame(frame_id, version)


@shared_task(name="tasks.precompute_tracks")
def precompute_tracks(_frame_results, scene_id: int, version: str) -> dict:
    from tasks.actions import precompute

    return precompute.precompute_tracks(scene_id, version)


@shared_task(name="tasks.precompute_failed")
def precompute_failed(request, exc, traceback, scene_id: int) -> None:
    """Error callback of the chord: the scene shows what went wrong."""
    from tasks.actions.precompute import mark_scene
    from tasks.models import Scene

    mark_scene(scene_id, Scene.Status.FAILED, f"{exc.__class__.__name__}: {exc}")


def start_precompute(scene):
    """Fan out one job per frame, then link tracks once all frames are done (a chord)."""
    from tasks.actions.precompute import model_version, reset_progress

    version = model_version()
    reset_progress(scene)
    frame_ids = list(scene.frames.order_by("index").values_list("pk", flat=True))
    header = [precompute_frame.si(fid, version) for fid in frame_ids]
    body = precompute_tracks.s(scene.pk, version)
    return chord(header)(body.on_error(precompute_failed.s(scene_id=scene.pk)))


from tasks.qa_jobs import qa_sweep, run_task_qa_job  # noqa: E402,F401  (registers the QA jobs)
