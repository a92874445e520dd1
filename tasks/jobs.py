"""Celery jobs of the annotation app. Each is small, idempotent and keyed (see tasks.actions.precompute)."""

from __future__ import annotations

import logging
import platform
import queue
import subprocess
import sys
import threading

from celery import current_app, shared_task
from django.conf import settings
from django.db import close_old_connections, connection

import sane
from tasks.actions import precompute
from tasks.models import Scene
from tasks.qa_jobs import qa_sweep, run_task_qa_job
from tasks.training_jobs import train_segmenter

# Celery looks for jobs in each app's ``jobs`` module: naming the QA and training jobs here registers them.
__all__ = ["health_check", "precompute_frame", "precompute_tracks", "precompute_failed", "start_precompute",
           "queue_precompute", "detach_precompute", "qa_sweep", "run_task_qa_job", "train_segmenter"]

log = logging.getLogger(__name__)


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
    """Fan out one job per frame, then link tracks once all frames are done (a chord).

    With a broker this queues the chord and returns at once; with none (the embedded default) the jobs
    run here, in-process, before it returns (``queue_precompute`` runs them in the background instead).
    """
    version = precompute.model_version(scene.project)  # the project's active model, else the geometric default
    precompute.reset_progress(scene)
    return precompute.launch(scene, version)


def runs_in_process() -> bool:
    """No broker: jobs run eagerly in the calling process (the embedded default)."""
    return bool(current_app.conf.task_always_eager)


def run_precompute_here(scene_id: int) -> None:
    """Run a scene's precompute in this process; a failure shows on the scene (eager jobs call no
    error callback)."""
    try:
        start_precompute(Scene.objects.get(pk=scene_id))
    except Exception as exc:  # noqa: BLE001 - recorded on the scene, which is all a manager sees
        log.exception("precompute of scene %s failed", scene_id)
        precompute.mark_scene(scene_id, Scene.Status.FAILED, f"{exc.__class__.__name__}: {exc}")


# The embedded default's background runner: one thread of this process works through the scenes
# queued to it, one after another (the web process stays responsive; progress shows in the admin).
_embedded_queue: queue.Queue[int] = queue.Queue()
_embedded_lock = threading.Lock()
_embedded_thread: threading.Thread | None = None


def _embedded_loop() -> None:
    while True:
        scene_id = _embedded_queue.get()
        try:
            close_old_connections()
            run_precompute_here(scene_id)
        finally:
            connection.close()  # this thread's own connection: never left open between scenes
            _embedded_queue.task_done()


def _run_in_background_thread(scene_id: int) -> None:
    global _embedded_thread
    with _embedded_lock:
        if _embedded_thread is None or not _embedded_thread.is_alive():
            _embedded_thread = threading.Thread(target=_embedded_loop, name="sane-precompute", daemon=True)
            _embedded_thread.start()
    _embedded_queue.put(scene_id)


def queue_precompute(scene) -> None:
    """Start a scene's precompute and return at once, with or without a broker (the admin action).

    With a broker the chord is queued for the workers. With none the scene is marked queued and a
    background thread of this process runs the jobs, scene after scene. Inside a transaction they run
    in-line instead: another connection could not see its uncommitted rows.
    """
    if not runs_in_process():
        start_precompute(scene)
    elif connection.in_atomic_block:
        run_precompute_here(scene.pk)
    else:
        precompute.reset_progress(scene)
        _run_in_background_thread(scene.pk)


def detach_precompute(scene_ids: list[int]) -> subprocess.Popen:
    """With no broker, a command that must exit at once: the scenes are marked queued and a detached
    ``manage.py precompute --wait`` process runs them (status and progress show in the admin)."""
    for scene in Scene.objects.filter(pk__in=scene_ids):
        precompute.reset_progress(scene)
    scenes = sum((["--scene", str(pk)] for pk in scene_ids), [])
    return subprocess.Popen(  # noqa: S603 - our own interpreter and command, no shell
        [sys.executable, str(settings.BASE_DIR / "manage.py"), "precompute", *scenes, "--wait"],
        cwd=settings.BASE_DIR, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
