"""Contexts loaded ahead, so a web process's first click on a frame costs what a later one does.

When a web process meets a frame (its points are fetched, or its context is needed), it loads the
stored one-click contexts of that frame and the next ones of the task in one background thread: the
worker moves on frame by frame, and any of the web processes may answer the next click. Only stored
contexts are loaded (precompute stores them); a frame without one is left to the click that needs
it. The thread touches no database: the frames' file names are read in the request beforehand.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from tasks.models import Frame

log = logging.getLogger(__name__)

AHEAD = 2  # frames after the one met
MAX_PENDING = 8  # loads queued at once; more are dropped (the click loads its own)

_executor: ThreadPoolExecutor | None = None
_pending: set = set()
_lock = threading.Lock()


def frames_ahead(frame: Frame, ahead: int = AHEAD, last_index: int | None = None) -> list[Frame]:
    """The ``ahead`` frames after ``frame`` in its scene, not past ``last_index`` (the task's last frame)."""
    top = frame.index + ahead if last_index is None else min(int(last_index), frame.index + ahead)
    return list(Frame.objects.filter(scene_id=frame.scene_id, index__gt=frame.index, index__lte=top)
                .only("id", "scene_id", "index", "point_file", "segmentation_file").order_by("index"))


def prefetch_contexts(frames: list[Frame], key: Callable, cached: Callable, load: Callable) -> int:
    """Queue ``load(frame)`` in the background for each frame whose ``key(frame)`` is neither
    ``cached(key)`` nor queued already; returns how many were queued. The engine module passes its
    cache's functions (``engine.prefetch_next``), so this one knows nothing of contexts."""
    queued = 0
    for frame in frames:
        k = key(frame)
        with _lock:
            if k in _pending or len(_pending) >= MAX_PENDING or cached(k):
                continue
            _pending.add(k)
        _pool().submit(_load, frame, k, load)
        queued += 1
    return queued


def pending_count() -> int:
    with _lock:
        return len(_pending)


def wait_idle(timeout: float = 10.0) -> bool:
    """Block until the queued loads are done (tests, and a process shutting down)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not pending_count():
            return True
        time.sleep(0.01)
    return False


def _pool() -> ThreadPoolExecutor:
    global _executor
    with _lock:
        if _executor is None:
            _executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sane-context-prefetch")
        return _executor


def _load(frame: Frame, key, load: Callable) -> None:
    try:
        load(frame)
    except Exception:  # noqa: BLE001 - a failed prefetch only costs the click its own load
        log.exception("prefetching the one-click context of frame %s failed", frame.pk)
    finally:
        with _lock:
            _pending.discard(key)
