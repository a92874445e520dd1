"""Time per object, from the annotation tool's events: one rule for the tool, QA and reports.

The timeline is the assignment's events in time order; a pause longer than ``IDLE_AFTER_S`` counts
``IDLE_AFTER_S``, and the time after a blur/hidden/idle event counts nothing (the annotator left).
"""

from __future__ import annotations

import numpy as np

from tasks.models import AnnotationEvent, Assignment, Box

IDLE_AFTER_S = 30.0  # a pause longer than this between two events counts only this long
PAUSE_KINDS = frozenset({"blur", "hidden", "idle"})  # the annotator left: the gap after counts nothing
BOX_EVENT_KINDS = frozenset({"box_create", "box_edit", "box_delete", "box_restore"})


def _timeline(assignment: Assignment):
    """(times in seconds, kinds, box ids) of the assignment's events, in time order, and the
    cumulative active time at each event (pauses longer than IDLE_AFTER_S count IDLE_AFTER_S,
    the time after a blur/hidden event counts nothing)."""
    rows = list(AnnotationEvent.objects.filter(assignment=assignment)
                .values_list("client_time", "at", "kind", "box_id"))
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


def annotation_time(assignment: Assignment, boxes: list[Box]) -> dict:
    """Seconds spent and objects made by one assignment: the paper's time per object.

    Seconds come from the events (``active_seconds``), else the assignment's stored
    ``active_seconds``, else each box's ``updated_at - created_at``, summed. Objects are the live
    boxes given (one per frame and track: a box carried forward counts again).
    """
    objects = len(boxes)
    out = {"objects": objects, "seconds": None, "per_object": None, "source": None}
    if objects == 0:
        return out
    seconds, source = None, None
    if AnnotationEvent.objects.filter(assignment=assignment).exists():
        total = active_seconds(assignment)
        if total > 0:
            seconds, source = total, "events"
    if seconds is None and assignment.active_seconds > 0:
        seconds, source = float(assignment.active_seconds), "active_seconds"
    if seconds is None:
        total = sum(max((b.updated_at - b.created_at).total_seconds(), 0.0) for b in boxes)
        if total > 0:
            seconds, source = total, "box_timestamps"
    if seconds is not None:
        out.update(seconds=float(seconds), per_object=float(seconds) / objects, source=source)
    return out
