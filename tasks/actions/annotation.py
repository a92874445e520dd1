"""What the annotation tool writes and asks: versioned boxes, events, one-click, tracking, submit.

Boxes are versioned: every accepted write bumps ``Box.version`` and names the version it was based
on, so a stale write (another tab, another device) is refused with ``Conflict`` instead of silently
overwriting. Writes are idempotent for the browser's retry queue: a create carries the browser's
``uid``, and an update whose result is already stored (the answer was lost on the way back) is
answered with the stored box instead of a conflict.

The engine runs in-process: one-click and re-fit use a per-frame ``FrameContext`` kept in a small
LRU cache, so only the first click on a frame pays for the segmentation and index.
"""

from __future__ import annotations

import gzip
import logging
import math
import re
import threading
import time
from collections import OrderedDict
from dataclasses import fields as dc_fields
from datetime import datetime

import numpy as np
from django.core.files.storage import default_storage
from django.db import IntegrityError, transaction
from django.db.models import Max
from django.utils import timezone

from sane.boxes import wrap_yaw
from sane.errors import InputError
from tasks.actions.frames import load_frame_points
from tasks.models import AnnotationEvent, Assignment, Box, Frame, ToolSettings

log = logging.getLogger(__name__)

OPEN_STATUSES = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS)
FEATURES = ("draw", "oneclick", "tracking", "proposals")
TRACKERS = ("copy", "motion", "guided")
MIN_SIZE, MAX_SIZE = 0.05, 40.0  # metres: what a box side may be
IDLE_AFTER_S = 30.0  # a pause longer than this between two events counts only this long
PAUSE_KINDS = frozenset({"blur", "hidden", "idle"})  # the annotator left: the gap after counts nothing
BOX_EVENT_KINDS = frozenset({"box_create", "box_edit", "box_delete", "box_restore"})
CONTEXT_CACHE_SIZE = 4


class AnnotationError(Exception):
    """A refused request; ``status`` is the HTTP status the API answers with."""

    status = 400

    def __init__(self, message: str, **extra):
        super().__init__(message)
        self.message = message
        self.extra = extra


class Conflict(AnnotationError):
    """A stale or clashing write; ``extra['current']`` is what the server holds."""

    status = 409


class Closed(AnnotationError):
    """The assignment no longer takes changes (submitted, approved, rejected, expired)."""

    status = 409


class FeatureDisabled(AnnotationError):
    status = 403


class NotFound(AnnotationError):
    status = 404


# --- the assignment ----------------------------------------------------------------------------

def tool_features(assignment: Assignment) -> list[str]:
    """Tools enabled by ``tool_config``: ``all``, ``manual`` (drawing only, the paper's baseline),
    or names joined by ``+`` (e.g. ``oneclick+tracking``); drawing is always there."""
    cfg = (assignment.tool_config or "all").strip().lower()
    if cfg in ("", "all"):
        return list(FEATURES)
    if cfg in ("manual", "baseline", "none"):
        return ["draw"]
    asked = set(re.split(r"[+,\s]+", cfg))
    return [f for f in FEATURES if f == "draw" or f in asked]


def require_feature(assignment: Assignment, feature: str) -> None:
    if feature not in tool_features(assignment):
        raise FeatureDisabled(f"{feature} is not enabled for this assignment (tool configuration "
                              f"{assignment.tool_config!r})")


def is_open(assignment: Assignment) -> bool:
    return assignment.status in OPEN_STATUSES


def ensure_open(assignment: Assignment) -> None:
    if not is_open(assignment):
        when = f" on {assignment.submitted_at:%Y-%m-%d %H:%M} UTC" if assignment.submitted_at else ""
        raise Closed(f"This assignment is {assignment.get_status_display()}{when}: it can no longer be changed.")


def frame_indices(assignment: Assignment) -> list[int]:
    return list(range(assignment.task.frame_start, assignment.task.frame_end + 1))


def assignment_frames(assignment: Assignment):
    task = assignment.task
    return Frame.objects.filter(scene_id=task.scene_id, index__gte=task.frame_start,
                                index__lte=task.frame_end).order_by("index")


def frame_in_range(assignment: Assignment, index) -> Frame:
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise InputError(f"frame must be a frame index, got {index!r}") from None
    task = assignment.task
    if not task.frame_start <= index <= task.frame_end:
        raise NotFound(f"frame {index} is not part of this assignment (frames {task.frame_start}-{task.frame_end})")
    frame = Frame.objects.filter(scene_id=task.scene_id, index=index).first()
    if frame is None:
        raise NotFound(f"frame {index} does not exist in this scene")
    return frame


def open_assignment(assignment: Assignment) -> Assignment:
    """The annotator opened the tool: an assigned assignment is now in progress."""
    if assignment.status == Assignment.Status.ASSIGNED:
        now = timezone.now()
        Assignment.objects.filter(pk=assignment.pk, status=Assignment.Status.ASSIGNED).update(
            status=Assignment.Status.IN_PROGRESS, started_at=now)
        assignment.status, assignment.started_at = Assignment.Status.IN_PROGRESS, now
    return assignment


# --- boxes -------------------------------------------------------------------------------------

def box_state(row: Box) -> dict:
    """The API form of a box: the engine's 7 numbers plus what the tool needs."""
    return {
        "uid": str(row.uid), "frame": row.frame.index, "track_id": row.track_id, "class_name": row.class_name,
        "source": row.source, "locked": row.locked, "deleted": row.deleted, "version": row.version,
        "box": [float(v) for v in row.as_array()],
        "created_at": row.created_at.isoformat() if row.created_at else None,
        "updated_at": row.updated_at.isoformat() if row.updated_at else None,
    }


def clean_geometry(values) -> np.ndarray:
    """A (7,) box with finite numbers, sane sizes and a wrapped yaw; InputError otherwise."""
    try:
        b = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError("box must be 7 numbers [x, y, z, l, w, h, yaw]") from None
    if b.shape != (7,):
        raise InputError(f"box must be 7 numbers [x, y, z, l, w, h, yaw], got {b.size}")
    if not np.all(np.isfinite(b)):
        raise InputError("box contains NaN or infinity")
    if np.any(b[3:6] < MIN_SIZE) or np.any(b[3:6] > MAX_SIZE):
        raise InputError(f"box length, width and height must lie between {MIN_SIZE} and {MAX_SIZE} m")
    if np.any(np.abs(b[:3]) > 1000):
        raise InputError("box centre is more than 1 km from the sensor")
    b[6] = float(wrap_yaw(b[6]))
    return b


def clean_class(assignment: Assignment, name) -> str:
    ontology = list(assignment.task.scene.project.ontology or [])
    if not isinstance(name, str) or name not in ontology:
        raise InputError(f"class must be one of the project's classes {ontology}, got {name!r}")
    return name


def clean_track_id(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise InputError(f"track_id must be an integer, got {value!r}")
    if not 0 <= int(value) < 1_000_000:
        raise InputError("track_id must lie in 0..999999")
    return int(value)


def next_track_id(assignment: Assignment) -> int:
    top = Box.objects.filter(assignment=assignment).aggregate(m=Max("track_id"))["m"]
    return 0 if top is None else int(top) + 1


def _same(row: Box, geometry: np.ndarray, class_name: str, track_id: int, locked: bool, deleted: bool) -> bool:
    return (np.allclose(row.as_array(), geometry, atol=1e-6, rtol=0) and row.class_name == class_name
            and row.track_id == track_id and bool(row.locked) == bool(locked) and bool(row.deleted) == bool(deleted))


def _when(client_time) -> datetime:
    """The browser's time of an action (queued writes arrive late), never in the future."""
    now = timezone.now()
    if client_time is None or client_time == "":
        return now
    if isinstance(client_time, str):
        from django.utils.dateparse import parse_datetime

        parsed = parse_datetime(client_time)
        if parsed is None:
            raise InputError(f"client_time is not an ISO 8601 time: {client_time!r}")
        client_time = parsed
    if timezone.is_naive(client_time):
        client_time = timezone.make_aware(client_time, timezone.utc)
    return min(client_time, now)


def _record(assignment, kind: str, frame=None, box=None, data=None, client_time=None, uid: str = "") -> None:
    AnnotationEvent.objects.create(assignment=assignment, frame=frame, box=box, kind=kind, data=data or {},
                                   client_time=_when(client_time), uid=uid or "")


def _track_clash(assignment, frame, track_id) -> Conflict:
    other = Box.objects.filter(assignment=assignment, frame=frame, track_id=track_id, deleted=False).first()
    return Conflict(f"Track {track_id} already has a box on frame {frame.index} "
                    f"({other.class_name if other else 'another box'}): pick another track id.",
                    current=box_state(other) if other else None)


@transaction.atomic
def create_box(assignment: Assignment, *, frame: int, box, class_name: str, source: str = Box.Source.MANUAL,
               track_id=None, locked: bool = False, uid=None, client_time=None, op_id: str = "") -> tuple[dict, bool]:
    """Store a new box; returns (state, created). A create resent with the same uid and content
    returns the stored box (created False); with other content it is a Conflict. ``op_id``: the
    browser's id of this write, recorded with its event (``apply_batch`` answers a resent op from it)."""
    ensure_open(assignment)
    frame_row = frame_in_range(assignment, frame)
    geometry = clean_geometry(box)
    class_name = clean_class(assignment, class_name)
    if source not in Box.Source.values:
        raise InputError(f"source must be one of {list(Box.Source.values)}, got {source!r}")
    if source == Box.Source.ONE_CLICK:
        require_feature(assignment, "oneclick")
    elif source == Box.Source.PROPOSAL:
        require_feature(assignment, "proposals")
    if uid is not None:
        existing = Box.objects.filter(assignment=assignment, uid=uid).select_related("frame").first()
        if existing is not None:
            same_track = track_id is None or existing.track_id == clean_track_id(track_id)
            if existing.frame_id == frame_row.pk and same_track and _same(
                    existing, geometry, class_name, existing.track_id, locked, existing.deleted):
                return box_state(existing), False
            raise Conflict(f"A box with id {uid} already exists (version {existing.version}) with other content.",
                           current=box_state(existing))
    track_id = next_track_id(assignment) if track_id is None else clean_track_id(track_id)
    kwargs = {"uid": uid} if uid is not None else {}
    try:
        with transaction.atomic():
            row = Box.objects.create(assignment=assignment, frame=frame_row, track_id=track_id, class_name=class_name,
                                     source=source, locked=bool(locked), **kwargs, **Box.geometry_kwargs(geometry))
    except IntegrityError:
        raise _track_clash(assignment, frame_row, track_id) from None
    _record(assignment, "box_create", frame_row, row, {"source": source, "track_id": track_id, "version": 1},
            client_time, op_id)
    return box_state(row), True


EDITABLE = ("box", "class_name", "track_id", "locked", "deleted")


@transaction.atomic
def update_box(assignment: Assignment, uid, version, changes: dict, client_time=None, op_id: str = "") -> dict:
    """Apply ``changes`` (any of box, class_name, track_id, locked, deleted) to the box at
    ``version``; the result has version + 1. A locked box refuses changes until it is unlocked."""
    ensure_open(assignment)
    unknown = sorted(set(changes) - set(EDITABLE))
    if unknown:
        raise InputError(f"cannot change {unknown}; editable: {list(EDITABLE)}")
    row = Box.objects.select_for_update().select_related("frame").filter(assignment=assignment, uid=uid).first()
    if row is None:
        raise NotFound(f"no box {uid} in this assignment")
    try:
        version = int(version)
    except (TypeError, ValueError):
        raise InputError("version (the box version this change is based on) is required") from None
    geometry = clean_geometry(changes["box"]) if "box" in changes else row.as_array()
    class_name = clean_class(assignment, changes["class_name"]) if "class_name" in changes else row.class_name
    track_id = clean_track_id(changes["track_id"]) if "track_id" in changes else row.track_id
    locked = bool(changes.get("locked", row.locked))
    deleted = bool(changes.get("deleted", row.deleted))
    if row.version != version:
        if row.version == version + 1 and _same(row, geometry, class_name, track_id, locked, deleted):
            return box_state(row)  # our own write, answered once already: the answer was lost
        raise Conflict(f"This box was changed elsewhere (another tab or device): the server has version "
                       f"{row.version}, this change was based on version {version}. The saved box is shown; "
                       f"make the change again if it is still needed.", current=box_state(row))
    shape_changed = not (np.allclose(row.as_array(), geometry, atol=1e-9, rtol=0) and row.class_name == class_name
                         and row.track_id == track_id)
    if row.locked and locked and (shape_changed or (deleted and not row.deleted)):
        raise AnnotationError("This box is locked (finalised): unlock it before changing or deleting it.",
                              current=box_state(row))
    changed = [name for name, old, new in (("class_name", row.class_name, class_name), ("track_id", row.track_id, track_id),
                                           ("locked", row.locked, locked), ("deleted", row.deleted, deleted))
               if old != new]
    if not np.allclose(row.as_array(), geometry, atol=1e-9, rtol=0):
        changed.append("box")
    for name, value in Box.geometry_kwargs(geometry).items():
        setattr(row, name, value)
    row.class_name, row.track_id, row.locked = class_name, track_id, locked
    was_deleted, row.deleted = row.deleted, deleted
    row.version += 1
    try:
        with transaction.atomic():
            row.save()
    except IntegrityError:
        raise _track_clash(assignment, row.frame, track_id) from None
    kind = "box_delete" if deleted and not was_deleted else "box_restore" if was_deleted and not deleted else "box_edit"
    _record(assignment, kind, row.frame, row, {"changed": changed, "version": row.version}, client_time, op_id)
    return box_state(row)


def delete_box(assignment: Assignment, uid, version, client_time=None) -> dict:
    return update_box(assignment, uid, version, {"deleted": True}, client_time)


def list_boxes(assignment: Assignment, frame: int | None = None, include_deleted: bool = False) -> list[dict]:
    rows = Box.objects.filter(assignment=assignment).select_related("frame")
    if frame is not None:
        rows = rows.filter(frame=frame_in_range(assignment, frame))
    if not include_deleted:
        rows = rows.filter(deleted=False)
    return [box_state(r) for r in rows.order_by("frame__index", "track_id", "id")]


def get_box(assignment: Assignment, uid) -> dict:
    row = Box.objects.filter(assignment=assignment, uid=uid).select_related("frame").first()
    if row is None:
        raise NotFound(f"no box {uid} in this assignment")
    return box_state(row)


# --- the browser's batch: box writes and events in order ------------------------------------------

def apply_batch(assignment: Assignment, ops: list[dict], events: list[dict]) -> dict:
    """Apply the browser's queued writes in order, each on its own; a box whose write was refused
    takes no later write of the same batch (they were based on it). Then store the events (checked
    first: a bad event refuses the whole batch before anything is written)."""
    event_rows = clean_events(assignment, events) if events else []
    results, refused = [], set()
    ids = [str(op.get("id") or "") for op in ops]
    applied = set(AnnotationEvent.objects.filter(assignment=assignment, uid__in=[i for i in ids if i])
                  .values_list("uid", flat=True))
    for op in ops:
        key, uid = op.get("id"), op.get("uid")
        if key and str(key) in applied:  # resent (its answer was lost): it is stored already
            try:
                results.append({"id": key, "uid": uid, "status": 200, "box": get_box(assignment, uid)})
            except NotFound:
                results.append({"id": key, "uid": uid, "status": 404, "detail": "this box no longer exists"})
            continue
        if uid in refused:
            results.append({"id": key, "uid": uid, "status": 409,
                            "detail": "skipped: an earlier change to this box was refused"})
            continue
        try:
            if op.get("op") == "create":
                s = dict(op.get("state") or {})
                state, created = create_box(
                    assignment, frame=s.get("frame"), box=s.get("box"), class_name=s.get("class_name"),
                    source=s.get("source", Box.Source.MANUAL), track_id=s.get("track_id"),
                    locked=bool(s.get("locked", False)), uid=uid, client_time=op.get("client_time"), op_id=key)
                results.append({"id": key, "uid": uid, "status": 201 if created else 200, "box": state})
            elif op.get("op") == "update":
                s = {k: v for k, v in (op.get("state") or {}).items() if k in EDITABLE}
                state = update_box(assignment, uid, op.get("base"), s, op.get("client_time"), op_id=key)
                results.append({"id": key, "uid": uid, "status": 200, "box": state})
            else:
                raise InputError(f"op must be 'create' or 'update', got {op.get('op')!r}")
        except (AnnotationError, InputError) as exc:
            refused.add(uid)
            status = getattr(exc, "status", 400)
            current = getattr(exc, "extra", {}).get("current")
            results.append({"id": key, "uid": uid, "status": status, "detail": _message(exc), "current": current,
                            "closed": isinstance(exc, Closed)})
            if isinstance(exc, Closed):
                break
    stored = record_events(assignment, events, event_rows) if event_rows else 0
    return {"results": results, "events_stored": stored}


def _message(exc) -> str:
    return getattr(exc, "message", None) or getattr(exc, "reason", None) or str(exc)


# --- events and time per object ------------------------------------------------------------------

def clean_events(assignment: Assignment, events: list[dict]) -> list[AnnotationEvent]:
    """The browser's events as unsaved rows, new ones only (by uid); InputError on a bad one."""
    frames = {f.index: f for f in assignment_frames(assignment)}
    uids = [str(e.get("uid") or "") for e in events]
    box_uids = {str(e.get("box")) for e in events if e.get("box")}
    boxes = {str(b.uid): b for b in Box.objects.filter(assignment=assignment, uid__in=list(box_uids))} if box_uids else {}
    known = set(AnnotationEvent.objects.filter(assignment=assignment, uid__in=[u for u in uids if u])
                .values_list("uid", flat=True))
    rows = []
    for e, uid in zip(events, uids):
        kind = str(e.get("kind") or "")
        if not kind or len(kind) > 40:
            raise InputError(f"event kind must be 1-40 characters, got {kind!r}")
        if kind in BOX_EVENT_KINDS or kind in ("oneclick", "track", "submit"):
            raise InputError(f"{kind} events are recorded by the server itself")
        frame = frames.get(e.get("frame")) if e.get("frame") is not None else None
        if e.get("frame") is not None and frame is None:
            raise InputError(f"event frame {e.get('frame')!r} is not part of this assignment")
        data = e.get("data") or {}
        if not isinstance(data, dict):
            raise InputError("event data must be an object")
        if uid and uid in known:
            continue
        known.add(uid)
        rows.append(AnnotationEvent(assignment=assignment, frame=frame, box=boxes.get(str(e.get("box"))), kind=kind,
                                    data=data, client_time=_when(e.get("client_time")), uid=uid))
    return rows


def record_events(assignment: Assignment, events, rows: list[AnnotationEvent] | None = None) -> int:
    """Store a batch of the browser's events (each once, by its uid); ``frame_view`` marks the
    frame visited. Returns how many were new."""
    rows = clean_events(assignment, events) if rows is None else rows
    AnnotationEvent.objects.bulk_create(rows, ignore_conflicts=True)
    visits = [r.frame.index for r in rows if r.kind == "frame_view" and r.frame is not None]
    if visits and is_open(assignment):
        with transaction.atomic():
            row = Assignment.objects.select_for_update().get(pk=assignment.pk)
            row.visited_frames = sorted(set(int(i) for i in row.visited_frames or []) | set(visits))
            row.last_frame = visits[-1]
            row.save(update_fields=["visited_frames", "last_frame"])
        assignment.visited_frames, assignment.last_frame = row.visited_frames, row.last_frame
    return len(rows)


def _timeline(assignment: Assignment):
    """(times in seconds, kinds, box ids) of the assignment's events, in time order, and the
    cumulative active time at each event (pauses longer than IDLE_AFTER_S count IDLE_AFTER_S,
    the time after a blur/hidden event counts nothing)."""
    rows = list(AnnotationEvent.objects.filter(assignment=assignment).values_list("client_time", "at", "kind", "box_id"))
    rows.sort(key=lambda r: (r[0] or r[1]))
    t = np.array([(r[0] or r[1]).timestamp() for r in rows], dtype=np.float64)
    kinds = [r[2] for r in rows]
    box_ids = [r[3] for r in rows]
    gaps = np.diff(t) if t.size > 1 else np.zeros(0)
    paused = np.array([k in PAUSE_KINDS for k in kinds[:-1]], dtype=bool)
    active = np.where(paused, 0.0, np.minimum(gaps, IDLE_AFTER_S))
    cumulative = np.concatenate([[0.0], np.cumsum(active)]) if t.size else np.zeros(0)
    return t, kinds, box_ids, cumulative


def active_seconds(assignment: Assignment) -> float:
    """Time the annotator worked on the assignment, idle time excluded."""
    _, _, _, cumulative = _timeline(assignment)
    return float(cumulative[-1]) if cumulative.size else 0.0


def object_times(assignment: Assignment) -> dict[int, float]:
    """Seconds per box (Box.pk): from its creation to its last edit, idle time excluded."""
    _, kinds, box_ids, cumulative = _timeline(assignment)
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    for i, (kind, box_id) in enumerate(zip(kinds, box_ids)):
        if box_id is None or kind not in BOX_EVENT_KINDS:
            continue
        first.setdefault(box_id, i)
        last[box_id] = i
    live = set(Box.objects.filter(assignment=assignment, deleted=False).values_list("pk", flat=True))
    return {b: float(cumulative[last[b]] - cumulative[first[b]]) for b in first if b in live}


def timing_summary(assignment: Assignment) -> dict:
    """Active time, objects, seconds per object (the paper's measure) and per-box edit times."""
    per_box = object_times(assignment)
    total = active_seconds(assignment)
    objects = Box.objects.filter(assignment=assignment, deleted=False).count()
    uid_of = dict(Box.objects.filter(pk__in=list(per_box)).values_list("pk", "uid"))
    return {
        "active_seconds": round(total, 3),
        "objects": objects,
        "seconds_per_object": round(total / objects, 3) if objects else None,
        "mean_edit_seconds": round(float(np.mean(list(per_box.values()))), 3) if per_box else None,
        "per_box": {str(uid_of[b]): round(s, 3) for b, s in per_box.items()},
        "idle_after_s": IDLE_AFTER_S,
    }


# --- per-annotator settings ----------------------------------------------------------------------

def default_settings(assignment: Assignment) -> dict:
    from sane.oneclick import OneClickParams

    project = assignment.task.scene.project
    radius = float(project.oneclick_params.get("radius", OneClickParams().radius)) if project.oneclick_params else \
        OneClickParams().radius
    return {"oneclick_radius": radius, "tracker": project.default_tracker or "guided", "point_size": 2.0,
            "color_mode": "height", "show_proposals": True, "show_unlikely_proposals": False}


SETTING_RULES = {
    "oneclick_radius": (float, 0.1, 2.0),
    "point_size": (float, 0.5, 8.0),
    "tracker": (str, TRACKERS, None),
    "color_mode": (str, ("height", "intensity"), None),
    "show_proposals": (bool, None, None),
    "show_unlikely_proposals": (bool, None, None),
}


def clean_settings(changes: dict) -> dict:
    out = {}
    for name, value in (changes or {}).items():
        if name not in SETTING_RULES:
            raise InputError(f"unknown setting {name!r}; known: {sorted(SETTING_RULES)}")
        kind, lo, hi = SETTING_RULES[name]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not lo <= value <= hi:
                raise InputError(f"{name} must be a number between {lo} and {hi}, got {value!r}")
            value = float(value)
        elif kind is str:
            if value not in lo:
                raise InputError(f"{name} must be one of {list(lo)}, got {value!r}")
        elif not isinstance(value, bool):
            raise InputError(f"{name} must be true or false, got {value!r}")
        out[name] = value
    return out


def _settings_row(assignment: Assignment, create: bool):
    if assignment.worker_id:
        owner = {"worker_id": assignment.worker_id}
    elif assignment.user_id:
        owner = {"user_id": assignment.user_id}
    else:
        owner = {"assignment_id": assignment.pk}
    if create:
        return ToolSettings.objects.get_or_create(**owner)[0]
    return ToolSettings.objects.filter(**owner).first()


def tool_settings(assignment: Assignment) -> dict:
    """The annotator's settings (kept per worker, across assignments) over the project's defaults."""
    row = _settings_row(assignment, create=False)
    out = default_settings(assignment)
    if row is not None:
        out.update({k: v for k, v in row.data.items() if k in SETTING_RULES})
    if "tracking" not in tool_features(assignment):
        out["tracker"] = "copy"
    return out


@transaction.atomic
def save_tool_settings(assignment: Assignment, changes: dict) -> dict:
    clean = clean_settings(changes)
    row = _settings_row(assignment, create=True)
    row = ToolSettings.objects.select_for_update().get(pk=row.pk)
    row.data = {**row.data, **clean}
    row.save()
    return tool_settings(assignment)


# --- the engine on stored frames ----------------------------------------------------------------

_contexts: OrderedDict = OrderedDict()
_contexts_lock = threading.Lock()
_build_lock = threading.Lock()


def _stored_segmentation(frame: Frame, n_points: int):
    """The precomputed class ids of the frame (Frame.segmentation_file), or None."""
    if not frame.segmentation_file:
        return None
    from sane.segmentation.base import SegmentationResult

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
    return SegmentationResult(ids, np.ones(n_points, dtype=np.float32), info={"segmenter": "precomputed"})


def frame_context(frame: Frame):
    """The one-click context of a frame, built once and kept in an LRU of CONTEXT_CACHE_SIZE frames."""
    key = (frame.pk, frame.point_file.name, frame.segmentation_file.name or "")
    with _contexts_lock:
        if key in _contexts:
            _contexts.move_to_end(key)
            return _contexts[key]
    with _build_lock:  # one build at a time; a second request for the same frame finds it built
        with _contexts_lock:
            if key in _contexts:
                return _contexts[key]
        from sane.oneclick import build_context

        points = load_frame_points(frame)
        ctx = build_context(points, segmentation=_stored_segmentation(frame, points.shape[0]))
        with _contexts_lock:
            _contexts[key] = ctx
            while len(_contexts) > CONTEXT_CACHE_SIZE:
                _contexts.popitem(last=False)
    return ctx


def clear_context_cache() -> None:
    with _contexts_lock:
        _contexts.clear()


def oneclick_params(assignment: Assignment, overrides: dict | None = None):
    """The project's one-click parameters, the annotator's radius, then the request's overrides."""
    from sane.oneclick import OneClickParams

    data = dict(assignment.task.scene.project.oneclick_params or {})
    data["radius"] = tool_settings(assignment)["oneclick_radius"]
    data.update(overrides or {})
    return OneClickParams.from_dict(data)


def one_click_at(assignment: Assignment, frame_index: int, click, overrides: dict | None = None) -> dict:
    """The engine's one-click on a stored frame: {ok, reason, box, class_name, point_count, ms}."""
    from sane.oneclick import one_click

    require_feature(assignment, "oneclick")
    frame = frame_in_range(assignment, frame_index)
    started = time.perf_counter()
    cold = not _is_cached(frame)
    ctx = frame_context(frame)
    result = one_click(ctx, click, oneclick_params(assignment, overrides))
    out = result.to_dict()
    out.pop("indices")
    out["point_count"] = int(result.indices.size)
    out["context_cached"] = not cold
    out["ms"] = round((time.perf_counter() - started) * 1000.0, 2)
    if out["class_name"] is not None and out["class_name"] not in (assignment.task.scene.project.ontology or []):
        out["class_name"] = None
    _record(assignment, "oneclick", frame, data={"ok": result.ok, "reason": result.reason, "ms": out["ms"],
                                                 "cold": cold})
    return out


def _is_cached(frame: Frame) -> bool:
    key = (frame.pk, frame.point_file.name, frame.segmentation_file.name or "")
    with _contexts_lock:
        return key in _contexts


def refit_box(assignment: Assignment, frame_index: int, box, class_name: str | None = None) -> list[float]:
    """Re-fit a box the annotator moved to the points it holds (footprint, heading and height)."""
    from sane.oneclick import fit_box_to_points

    frame = frame_in_range(assignment, frame_index)
    hint = clean_geometry(box)
    ctx = frame_context(frame)
    fitted = fit_box_to_points(ctx.points[:, :3], hint_box=hint, ground=ctx.ground, class_name=class_name,
                               params=oneclick_params(assignment), visibility=ctx.range_image)
    return [float(v) for v in clean_geometry(fitted)]


def estimate_box_height(assignment: Assignment, frame_index: int, box) -> list[float]:
    """Bottom on the ground, top at the highest point over the footprint; the footprint is kept."""
    from sane.oneclick import estimate_height

    frame = frame_in_range(assignment, frame_index)
    b = clean_geometry(box)
    ctx = frame_context(frame)
    return [float(v) for v in clean_geometry(estimate_height(ctx.points[:, :3], b, ctx.ground))]


def tracking_params(assignment: Assignment):
    from sane.tracking import TrackingParams

    data = dict(assignment.task.scene.project.tracking_params or {})
    known = {f.name for f in dc_fields(TrackingParams)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"project tracking parameters not known to the engine: {unknown}")
    return TrackingParams(**data)


def _frame_time(frame: Frame, dt: float) -> float:
    return float(frame.timestamp) if frame.timestamp is not None else frame.index * dt


def track_to_next(assignment: Assignment, from_index: int, boxes: list[dict], method: str | None = None,
                  obstacles=None) -> dict:
    """Carry ``boxes`` ([{track_id, box}] of frame ``from_index``) to the next frame.

    The annotator's earlier boxes of the same tracks feed the motion model (with the frames'
    poses, so ego motion is not object motion). ``obstacles``: boxes already final in the next
    frame (locked, or edited there): the tracker never moves them and keeps the others off them.
    Returns {"to_frame", "method", "boxes": [{track_id, box}], "ms"}; nothing is stored.
    """
    from sane.tracking import Observation, motion_only, track_next_frame

    method = method or tool_settings(assignment)["tracker"]
    if method not in TRACKERS:
        raise InputError(f"tracker must be one of {list(TRACKERS)}, got {method!r}")
    if method != "copy":
        require_feature(assignment, "tracking")
    src = frame_in_range(assignment, from_index)
    dst = frame_in_range(assignment, int(from_index) + 1)
    started = time.perf_counter()
    track_ids = [clean_track_id(b.get("track_id")) for b in boxes]
    if len(set(track_ids)) != len(track_ids):
        raise InputError("each track may appear once in the boxes to carry")
    prev = np.array([clean_geometry(b.get("box")) for b in boxes]).reshape(-1, 7)
    obst = np.array([clean_geometry(b) for b in (obstacles or [])]).reshape(-1, 7)
    out = prev.copy()
    if prev.shape[0] and method != "copy":
        params = tracking_params(assignment)
        scene = src.scene
        poses = scene.has_poses
        earlier = (Box.objects.filter(assignment=assignment, deleted=False, track_id__in=track_ids,
                                      frame__scene_id=scene.pk, frame__index__lt=src.index,
                                      frame__index__gte=src.index - params.max_history)
                   .select_related("frame").order_by("frame__index"))
        history: dict[int, list] = {t: [] for t in track_ids}
        for row in earlier:
            history[row.track_id].append(Observation(row.as_array(), _frame_time(row.frame, params.dt),
                                                     row.frame.pose_array() if poses else None))
        hist = [history[t] for t in track_ids]
        common = dict(time_prev=_frame_time(src, params.dt), time_next=_frame_time(dst, params.dt))
        pose_prev = src.pose_array() if poses else None
        pose_next = dst.pose_array() if poses else None
        if method == "motion":
            out = motion_only(prev, hist, pose_prev, pose_next, params, **common)
        else:
            points = frame_context(dst).points if _is_cached(dst) else load_frame_points(dst)
            out = track_next_frame(prev, hist, points, pose_prev, pose_next, params, method="guided",
                                   obstacles=obst if obst.shape[0] else None, **common)
    result = [{"track_id": t, "box": [float(v) for v in clean_geometry(b)]} for t, b in zip(track_ids, out)]
    ms = round((time.perf_counter() - started) * 1000.0, 2)
    _record(assignment, "track", dst, data={"method": method, "boxes": len(result), "ms": ms, "from": src.index})
    return {"to_frame": dst.index, "method": method, "boxes": result, "ms": ms}


# --- proposals ---------------------------------------------------------------------------------

def frame_proposals(assignment: Assignment, frame_index: int) -> list[dict]:
    """The frame's precomputed proposals (automatic and tracked) of the newest model version."""
    require_feature(assignment, "proposals")
    frame = frame_in_range(assignment, frame_index)
    version = frame.proposals.order_by("-id").values_list("model_version", flat=True).first()
    if version is None:
        return []
    ontology = set(assignment.task.scene.project.ontology or [])
    rows = frame.proposals.filter(model_version=version).order_by("kind", "ordinal")
    return [{"id": p.pk, "kind": p.kind, "class_name": p.class_name if p.class_name in ontology else None,
             "score": float(p.score), "point_count": p.point_count, "track_key": p.track_key,
             "box": [float(v) for v in p.as_array()]} for p in rows]


# --- submit ------------------------------------------------------------------------------------

def submit(assignment: Assignment) -> dict:
    """Check every frame was visited, then end the assignment (status submitted, submitted_at,
    active_seconds). The crowd side is told afterwards (its answer, e.g. a completion code, is
    passed back to the annotator)."""
    with transaction.atomic():
        row = Assignment.objects.select_for_update().select_related("task").get(pk=assignment.pk)
        ensure_open(row)
        missing = sorted(set(frame_indices(row)) - set(int(i) for i in row.visited_frames or []))
        if missing:
            shown = ", ".join(str(i) for i in missing[:10]) + (" ..." if len(missing) > 10 else "")
            raise AnnotationError(f"Visit every frame before submitting: frame(s) {shown} not visited yet.",
                                  missing=missing)
        row.active_seconds = active_seconds(row)
        row.status = Assignment.Status.SUBMITTED
        row.submitted_at = timezone.now()
        row.save(update_fields=["active_seconds", "status", "submitted_at"])
        _record(row, "submit", data={"boxes": Box.objects.filter(assignment=row, deleted=False).count()})
    assignment.status, assignment.submitted_at, assignment.active_seconds = row.status, row.submitted_at, \
        row.active_seconds
    out = {"status": row.status, "submitted_at": row.submitted_at.isoformat(), "active_seconds": row.active_seconds,
           "boxes": Box.objects.filter(assignment=row, deleted=False).count(), "crowd": _tell_crowd(row)}
    from tasks.qa_jobs import assignment_submitted

    assignment_submitted(row)  # queues the task's QA job once all its assignments are in
    return out


def _tell_crowd(assignment: Assignment) -> dict:
    """Hand the submission to the crowd side (completion code, MTurk's externalSubmit)."""
    from workers.actions import submission

    try:
        answer = submission.on_assignment_submitted(assignment)
    except Exception as exc:  # noqa: BLE001 - the submission is stored; the crowd side retries on its own
        log.exception("crowd hook failed for assignment %s", assignment.pk)
        return {"error": f"{exc.__class__.__name__}: {exc}"}
    return answer if isinstance(answer, dict) else {}

