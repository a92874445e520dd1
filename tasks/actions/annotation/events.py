"""The browser's events (views, pauses, tool use, actions): checked, stored once each, frames marked visited.

An ``action`` event (``tasks.effort``: one per user action that creates or changes a box) must say
which kind it is in ``data.what``; its ``box`` (a box uid) may name a box created in the same batch.
A decision about a track proposal (``track_accept``, ``track_reject``, ``track_reopen``) is checked by
``track_decisions``.
"""

from __future__ import annotations

import uuid

from django.core.exceptions import ValidationError
from django.db import transaction

from sane.errors import InputError
from tasks.actions.annotation.assignment import assignment_frames, is_open
from tasks.actions.annotation.boxes import _when
from tasks.actions.annotation.track_decisions import TRACK_EVENT_KINDS, clean_track_event
from tasks.effort import ACTION_KIND, ACTION_WHATS
from tasks.models import AnnotationEvent, Assignment, Box
from tasks.timing import BOX_EVENT_KINDS

SERVER_KINDS = ("oneclick", "track", "carry", "interpolate", "track_size", "submit")  # the server records these


def clean_events(assignment: Assignment, events: list[dict], refused: list | None = None,
                 known: set[str] | None = None) -> list[AnnotationEvent]:
    """The browser's events as unsaved rows, new ones only (by uid); InputError on a bad one, or,
    given a ``refused`` list, each bad one appended to it as (its index, uid, reason) and left out.
    ``known``: the stored uids among these events, when the caller looked them up already."""
    wanted = {e.get("frame") for e in events if isinstance(e.get("frame"), int)}
    frames = {f.index: f for f in assignment_frames(assignment).filter(index__in=wanted).only("id", "index")} \
        if wanted else {}
    uids = [str(e.get("uid") or "") for e in events]
    box_uids = {str(e.get("box")) for e in events if e.get("box") and _is_uuid(e.get("box"))}
    named = Box.objects.filter(assignment=assignment, uid__in=list(box_uids)).only("id", "uid") if box_uids else []
    boxes = {str(b.uid): b for b in named}
    if known is None:
        known = stored_uids(assignment, uids)
    rows = []
    for i, (e, uid) in enumerate(zip(events, uids)):
        try:
            row = _clean_event(assignment, e, uid, frames, boxes, known)
        except InputError as exc:
            if refused is None:
                raise
            refused.append((i, uid or None, exc.reason))
            continue
        if row is not None:
            rows.append(row)
    return rows


def stored_uids(assignment: Assignment, uids) -> set[str]:
    """Which of these event (or write) uids the assignment has stored already."""
    uids = [u for u in uids if u]
    return set(AnnotationEvent.objects.filter(assignment_id=assignment.pk, uid__in=uids)
               .values_list("uid", flat=True)) if uids else set()


def _clean_event(assignment, e, uid, frames, boxes, known) -> AnnotationEvent | None:
    kind = str(e.get("kind") or "")
    if not kind or len(kind) > 40:
        raise InputError(f"event kind must be 1-40 characters, got {kind!r}")
    if kind in BOX_EVENT_KINDS or kind in SERVER_KINDS:
        raise InputError(f"{kind} events are recorded by the server itself")
    frame = frames.get(e.get("frame")) if e.get("frame") is not None else None
    if e.get("frame") is not None and frame is None:
        raise InputError(f"event frame {e.get('frame')!r} is not part of this assignment")
    data = e.get("data") or {}
    if not isinstance(data, dict):
        raise InputError("event data must be an object")
    if kind == ACTION_KIND and data.get("what") not in ACTION_WHATS:
        raise InputError(f"an action event's data.what must be one of {list(ACTION_WHATS)}, "
                         f"got {data.get('what')!r}")
    if kind in TRACK_EVENT_KINDS:
        clean_track_event(assignment, kind, data)
    if uid and uid in known:
        return None
    known.add(uid)
    row = AnnotationEvent(assignment=assignment, frame=frame, box=boxes.get(str(e.get("box"))), kind=kind,
                          data=data, client_time=_when(e.get("client_time")), uid=uid)
    row.box_uid = str(e.get("box") or "")  # a box the same batch creates is found when the rows are stored
    return row


def _is_uuid(value) -> bool:
    try:
        uuid.UUID(str(value))
    except ValueError:
        return False
    return True


def _link_new_boxes(assignment: Assignment, rows: list[AnnotationEvent]) -> None:
    """Rows naming a box that did not exist when they were checked (created by the same batch)."""
    waiting = {r.box_uid for r in rows if r.box_id is None and getattr(r, "box_uid", "")}
    if not waiting:
        return
    try:
        found = {str(b.uid): b for b in Box.objects.filter(assignment=assignment, uid__in=list(waiting))}
    except ValidationError:  # not a uuid: the event keeps no box
        found = {}
    for r in rows:
        if r.box_id is None and getattr(r, "box_uid", "") in found:
            r.box = found[r.box_uid]


def record_events(assignment: Assignment, events, rows: list[AnnotationEvent] | None = None) -> int:
    """Store a batch of the browser's events (each once, by its uid); ``frame_view`` marks the
    frame visited. Returns how many were new."""
    rows = clean_events(assignment, events) if rows is None else rows
    _link_new_boxes(assignment, rows)
    AnnotationEvent.objects.bulk_create(rows, ignore_conflicts=True)
    visits = [r.frame.index for r in rows if r.kind == "frame_view" and r.frame is not None]
    seen = {int(i) for i in assignment.visited_frames or []}
    if visits and set(visits) <= seen and assignment.last_frame == visits[-1]:
        return len(rows)  # nothing new to mark: no write
    if visits and is_open(assignment):
        with transaction.atomic():
            row = Assignment.objects.select_for_update().get(pk=assignment.pk)
            row.visited_frames = sorted(set(int(i) for i in row.visited_frames or []) | set(visits))
            row.last_frame = visits[-1]
            row.save(update_fields=["visited_frames", "last_frame"])
        assignment.visited_frames, assignment.last_frame = row.visited_frames, row.last_frame
    return len(rows)
