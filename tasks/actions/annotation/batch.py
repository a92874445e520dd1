"""The browser's batch: its queued box writes and events, applied in order."""

from __future__ import annotations

from sane.errors import InputError
from tasks.actions.annotation.boxes import EDITABLE, create_box, get_box, update_box
from tasks.actions.annotation.errors import AnnotationError, Closed, NotFound
from tasks.actions.annotation.events import clean_events, record_events, stored_uids
from tasks.models import Assignment, Box


def apply_batch(assignment: Assignment, ops: list[dict], events: list[dict]) -> dict:
    """Apply the browser's queued writes in order, each on its own; a box whose write was refused
    takes no later write of the same batch (they were based on it). Then store the events, each
    checked on its own: a bad one is answered in ``events_refused`` (index, uid, 400, detail) and
    the others are stored. An op the API already refused arrives as ``{"id", "uid", "invalid": why}``."""
    refused_events: list = []
    ids = [str(op.get("id") or "") for op in ops]
    event_uids = [str(e.get("uid") or "") for e in events]
    seen = stored_uids(assignment, ids + event_uids)  # one look-up for both: writes and events share uids
    event_rows = clean_events(assignment, events, refused_events, known=seen & set(event_uids)) if events else []
    results, refused = [], set()
    applied = seen & set(ids)
    for op in ops:
        key, uid = op.get("id"), op.get("uid")
        if "invalid" in op:
            refused.add(uid)
            results.append({"id": key, "uid": uid, "status": 400, "detail": op["invalid"]})
            continue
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
                    locked=bool(s.get("locked", False)), uid=uid, client_time=op.get("client_time"), op_id=key,
                    interpolated=bool(s.get("interpolated", False)))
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
    return {"results": results, "events_stored": stored,
            "events_refused": [{"index": i, "uid": uid, "status": 400, "detail": why}
                               for i, uid, why in refused_events]}


def _message(exc) -> str:
    return getattr(exc, "message", None) or getattr(exc, "reason", None) or str(exc)
