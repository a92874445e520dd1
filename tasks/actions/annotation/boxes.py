"""Versioned boxes: every accepted write bumps ``Box.version`` and names the version it was based on.

A stale write (another tab, another device) is refused with ``Conflict`` instead of silently
overwriting. Writes are idempotent for the browser's retry queue: a create carries the browser's
``uid``, and an update whose result is already stored (the answer was lost on the way back) is
answered with the stored box instead of a conflict.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np
from django.db import IntegrityError, transaction
from django.db.models import Max
from django.utils import timezone
from django.utils.dateparse import parse_datetime

from sane.boxes import wrap_yaw
from sane.errors import InputError
from tasks.actions.annotation.assignment import ensure_open, frame_in_range, require_feature
from tasks.actions.annotation.errors import AnnotationError, Conflict, NotFound
from tasks.models import AnnotationEvent, Assignment, Box

MIN_SIZE, MAX_SIZE = 0.05, 40.0  # metres: what a box side may be
EDITABLE = ("box", "class_name", "track_id", "locked", "deleted", "interpolated")


def box_state(row: Box) -> dict:
    """The API form of a box: the engine's 7 numbers plus what the tool needs."""
    return {
        "uid": str(row.uid), "frame": row.frame.index, "track_id": row.track_id, "class_name": row.class_name,
        "source": row.source, "locked": row.locked, "deleted": row.deleted, "interpolated": row.interpolated,
        "version": row.version,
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


def _same(row: Box, geometry: np.ndarray, class_name: str, track_id: int, locked: bool, deleted: bool,
          interpolated: bool | None = None) -> bool:
    return (np.allclose(row.as_array(), geometry, atol=1e-6, rtol=0) and row.class_name == class_name
            and row.track_id == track_id and bool(row.locked) == bool(locked) and bool(row.deleted) == bool(deleted)
            and (interpolated is None or bool(row.interpolated) == bool(interpolated)))


def _when(client_time) -> datetime:
    """The browser's time of an action (queued writes arrive late), never in the future."""
    now = timezone.now()
    if client_time is None or client_time == "":
        return now
    if isinstance(client_time, str):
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
               track_id=None, locked: bool = False, uid=None, client_time=None, op_id: str = "",
               interpolated: bool = False) -> tuple[dict, bool]:
    """Store a new box; returns (state, created). A create resent with the same uid and content
    returns the stored box (created False); with other content it is a Conflict. ``op_id``: the
    browser's id of this write, recorded with its event (``apply_batch`` answers a resent op from it).
    ``interpolated``: the tool filled this box between two keyframes (``interpolate_track``); the
    mark stays until the annotator edits or confirms the box."""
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
    elif source == Box.Source.TRACK:
        require_feature(assignment, "tracks")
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
                                     source=source, locked=bool(locked), interpolated=bool(interpolated), **kwargs,
                                     **Box.geometry_kwargs(geometry))
    except IntegrityError:
        raise _track_clash(assignment, frame_row, track_id) from None
    data = {"source": source, "track_id": track_id, "version": 1, **({"interpolated": True} if interpolated else {})}
    _record(assignment, "box_create", frame_row, row, data, client_time, op_id)
    return box_state(row), True


@transaction.atomic
def update_box(assignment: Assignment, uid, version, changes: dict, client_time=None, op_id: str = "") -> dict:
    """Apply ``changes`` (any of box, class_name, track_id, locked, deleted, interpolated) to the box
    at ``version``; the result has version + 1. A locked box refuses changes until it is unlocked.
    Any accepted change clears the box's ``interpolated`` mark (the annotator touched it) unless the
    change names ``interpolated`` itself (the tool's undo puts the mark back that way; ``false`` alone
    is the explicit confirm)."""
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
    interpolated = bool(changes["interpolated"]) if "interpolated" in changes else False
    if row.version != version:
        if row.version == version + 1 and _same(row, geometry, class_name, track_id, locked, deleted,
                                                interpolated if "interpolated" in changes else None):
            return box_state(row)  # our own write, answered once already: the answer was lost
        raise Conflict(f"This box was changed elsewhere (another tab or device): the server has version "
                       f"{row.version}, this change was based on version {version}. The saved box is shown; "
                       f"make the change again if it is still needed.", current=box_state(row))
    shape_changed = not (np.allclose(row.as_array(), geometry, atol=1e-9, rtol=0) and row.class_name == class_name
                         and row.track_id == track_id)
    if row.locked and locked and (shape_changed or (deleted and not row.deleted)):
        raise AnnotationError("This box is locked (finalised): unlock it before changing or deleting it.",
                              current=box_state(row))
    compared = (("class_name", row.class_name, class_name), ("track_id", row.track_id, track_id),
                ("locked", row.locked, locked), ("deleted", row.deleted, deleted),
                ("interpolated", row.interpolated, interpolated))
    changed = [name for name, old, new in compared if old != new]
    if not np.allclose(row.as_array(), geometry, atol=1e-9, rtol=0):
        changed.append("box")
    for name, value in Box.geometry_kwargs(geometry).items():
        setattr(row, name, value)
    row_track = row.track_id
    row.class_name, row.track_id, row.locked, row.interpolated = class_name, track_id, locked, interpolated
    was_deleted, row.deleted = row.deleted, deleted
    moved_track, row.version = track_id != row_track, row.version + 1
    if not moved_track:  # only a new track id can clash with another box
        row.save()
    else:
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
