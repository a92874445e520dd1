"""Each frame's one-click context built once for all processes, and kept in memory for the next click.

One-click and re-fit use a per-frame ``FrameContext`` kept in a small LRU cache, bounded in frames
and in bytes (a frame of a million points holds several times a KITTI frame's). Precompute stores it
in the default storage (``context_storage_name``), and a process that finds none builds it once and
stores it, so a first click elsewhere only loads it (``sane.oneclick.store``). Every context is built
with the scene's sensor profile (``tasks.actions.sensor``), when the scene has one.
"""

from __future__ import annotations

import gzip
import hashlib
import logging
import threading
from collections import OrderedDict

import numpy as np
from django.conf import settings
from django.core.files.storage import default_storage

from sane.errors import InputError
from sane.oneclick import OneClickParams, build_context
from sane.oneclick.store import context_from_bytes, context_to_bytes, context_version
from sane.segmentation.base import SegmentationResult
from tasks.actions.annotation import prefetch
from tasks.actions.annotation.assignment import tool_features
from tasks.actions.frames import context_folder, load_frame_points, save_file
from tasks.actions.sensor import scene_sensor
from tasks.models import Assignment, Frame

log = logging.getLogger(__name__)

CONTEXT_CACHE_SIZE = 8  # frames; settings.SANE_CONTEXT_CACHE_FRAMES overrides it (a KITTI frame's context is ~10 MB)
CONTEXT_CACHE_MB = 512  # and at most this much (SANE_CONTEXT_CACHE_MB): a million-point frame's is ~50-80 MB


def context_cache_size() -> int:
    return max(1, int(getattr(settings, "SANE_CONTEXT_CACHE_FRAMES", CONTEXT_CACHE_SIZE)))


def context_cache_bytes() -> int:
    return max(1, int(float(getattr(settings, "SANE_CONTEXT_CACHE_MB", CONTEXT_CACHE_MB)) * 1e6))


def context_nbytes(ctx) -> int:
    """The bytes of the arrays a context holds in memory (the frame's points, segmentation, ground
    model and range image included; the KD-tree over the voxels adds about a tenth)."""
    seen, total = set(), 0
    for part in (ctx, ctx.segmentation, ctx.ground, ctx.range_image):
        for value in vars(part).values():
            if isinstance(value, np.ndarray) and id(value) not in seen:
                seen.add(id(value))
                total += value.nbytes
    return total


_contexts: OrderedDict = OrderedDict()
_context_bytes: dict = {}
_contexts_lock = threading.Lock()
_build_lock = threading.Lock()


def _stored_segmentation(frame: Frame, n_points: int):
    """The precomputed class ids of the frame (Frame.segmentation_file), or None."""
    if not frame.segmentation_file:
        return None
    try:
        with default_storage.open(frame.segmentation_file.name, "rb") as fh:
            ids = np.frombuffer(gzip.decompress(fh.read()), dtype=np.int8).copy()
    except (OSError, EOFError) as exc:
        log.warning("segmentation file of frame %s unreadable (%s): segmenting again", frame.pk, exc)
        return None
    if ids.shape[0] != n_points:
        log.warning("segmentation file of frame %s has %d ids for %d points: segmenting again",
                    frame.pk, ids.shape[0], n_points)
        return None
    return precomputed_segmentation(ids)


def precomputed_segmentation(class_ids) -> SegmentationResult:
    """The segmentation one-click builds a frame's context from when precompute has segmented it."""
    ids = np.asarray(class_ids, dtype=np.int8)
    return SegmentationResult(ids, np.ones(ids.shape[0], dtype=np.float32), info={"segmenter": "precomputed"})


def _context_key(frame: Frame) -> tuple:
    return (frame.pk, frame.point_file.name, frame.segmentation_file.name or "")


def context_storage_name(frame: Frame) -> str:
    """Where the frame's built context is stored: a name derived from the frame's point and
    segmentation files, the engine's context version and the index parameters, so a changed
    file or engine never reads a stale context (a scene's profile measured again removes its
    stored contexts: ``tasks.actions.sensor.measure_scene``)."""
    prm = OneClickParams()
    tag = "|".join([frame.point_file.name, frame.segmentation_file.name or "", context_version(),
                    repr(float(prm.voxel)), repr(float(prm.grow_z_scale))])
    digest = hashlib.sha1(tag.encode()).hexdigest()[:16]
    return f"{context_folder(frame.scene_id)}/{frame.index:06d}-{digest}.ctx.npz"


def store_frame_context(frame: Frame, ctx) -> str | None:
    """Save a built context under ``context_storage_name(frame)``, unless one is there already."""
    name = context_storage_name(frame)
    try:
        if default_storage.exists(name):
            return name
        return save_file(name, context_to_bytes(ctx))
    except OSError as exc:  # the context is a cache: a failed write only costs a later build
        log.warning("one-click context of frame %s not stored (%s)", frame.pk, exc)
        return None


def _load_stored_context(frame: Frame, points, segmentation):
    name = context_storage_name(frame)
    try:
        if not default_storage.exists(name):
            return None
        with default_storage.open(name, "rb") as fh:
            blob = fh.read()
        return context_from_bytes(blob, points, segmentation)
    except (OSError, InputError) as exc:
        log.warning("stored one-click context of frame %s unusable (%s): building it again", frame.pk, exc)
        try:  # so the rebuilt one takes its place
            default_storage.delete(name)
        except OSError:
            pass
        return None


def load_or_build_context(frame: Frame, store: bool = True):
    """The frame's context from storage, else built (and stored, so no other process builds it)."""
    points = load_frame_points(frame)
    segmentation = _stored_segmentation(frame, points.shape[0])
    ctx = _load_stored_context(frame, points, segmentation)
    if ctx is None:
        ctx = build_context(points, segmentation=segmentation, sensor=scene_sensor(frame.scene))
        if store:
            store_frame_context(frame, ctx)
    return ctx


def frame_context(frame: Frame):
    """The one-click context of a frame, loaded from storage (or built once and stored) and kept in
    an LRU of ``context_cache_size()`` frames (a first meeting costs a load, ~10 ms, not a build)."""
    key = _context_key(frame)
    with _contexts_lock:
        if key in _contexts:
            _contexts.move_to_end(key)
            return _contexts[key]
    with _build_lock:  # one build at a time; a second request for the same frame finds it built
        with _contexts_lock:
            if key in _contexts:
                return _contexts[key]
        ctx = load_or_build_context(frame)
        _remember(key, ctx)
    prefetch_contexts(prefetch.frames_ahead(frame))  # the worker moves on: load the next ones now
    return ctx


def prefetch_contexts(frames) -> int:
    """Load these frames' stored contexts into this process's cache in the background (``prefetch``)."""
    return prefetch.prefetch_contexts(frames, context_key, is_context_cached, load_stored_into_cache)


def warm_frame(assignment: Assignment, frame: Frame) -> int:
    """The tool opened ``frame`` (its points were fetched): load its context and the next frame's
    in the background, when the assignment can one-click at all."""
    if "oneclick" not in tool_features(assignment):
        return 0
    return prefetch_contexts([frame, *prefetch.frames_ahead(frame, 1, assignment.task.frame_end)])


def _remember(key, ctx) -> None:
    """Keep ``ctx``, dropping the least recently used contexts beyond ``context_cache_size()`` frames
    or ``context_cache_bytes()`` (the newest is always kept)."""
    size = context_nbytes(ctx)
    with _contexts_lock:
        _contexts[key] = ctx
        _context_bytes[key] = size
        _contexts.move_to_end(key)
        budget = context_cache_bytes()
        while len(_contexts) > context_cache_size() or (len(_contexts) > 1 and sum(_context_bytes.values()) > budget):
            old, _ = _contexts.popitem(last=False)
            _context_bytes.pop(old, None)


def context_key(frame: Frame) -> tuple:
    """What identifies a frame's context in the cache (its files: a re-imported frame is another)."""
    return _context_key(frame)


def is_context_cached(key) -> bool:
    with _contexts_lock:
        return key in _contexts


def load_stored_into_cache(frame: Frame) -> bool:
    """Load the frame's STORED context into this process's cache (never builds one: that is the
    click's or precompute's work); True when it is cached afterwards. Used by ``prefetch``."""
    key = _context_key(frame)
    with _build_lock:  # a click on this frame meanwhile waits for this load instead of loading it again
        if is_context_cached(key):
            return True
        if not default_storage.exists(context_storage_name(frame)):
            return False
        points = load_frame_points(frame)
        ctx = _load_stored_context(frame, points, _stored_segmentation(frame, points.shape[0]))
        if ctx is None:
            return False
        _remember(key, ctx)
        return True


def cached_frame_count() -> int:
    with _contexts_lock:
        return len(_contexts)


def cached_context_bytes() -> int:
    with _contexts_lock:
        return sum(_context_bytes.values())


def clear_context_cache() -> None:
    with _contexts_lock:
        _contexts.clear()
        _context_bytes.clear()


def _is_cached(frame: Frame) -> bool:
    key = _context_key(frame)
    with _contexts_lock:
        return key in _contexts
