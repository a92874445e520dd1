"""Actions per object, from the annotation tool's ``action`` events: one rule for the tool, QA and reports.

The browser records one ``action`` event for every user action that creates or changes a box, with
``data.what`` saying which kind:

- ``key``: an edit key press (move, rotate, resize, lock, delete, re-fit, height, undo, redo; the
  button of such an action too), each press counted even when the tool saves several as one write;
- ``drag``: the end of a drag that changed a box (move, resize or rotate in a 2D view);
- ``click``: a one-click click (also one that found no object: the annotator made it);
- ``draw``: a box drawn by hand;
- ``accept``: accepting a proposal (Enter), or all shown ones at once (Shift+P, one action);
- ``carry``: carrying boxes to the next frame (→/N, or T), one action for all boxes carried;
- ``class``: setting a box's class (a number key or the class list);
- ``accept_track``: accepting a whole-track pre-label (the ``auto`` tool): its boxes on all its
  frames, one action;
- ``reject_track``: rejecting one (hidden on all its frames), one action.

``actions_per_object`` = the assignment's action events / its live objects (the same objects as time
per object, ``tasks.timing.annotation_time``: one per frame and track, so a carried box counts again).
Every action counts, also those on boxes deleted later: they were effort all the same.
"""

from __future__ import annotations

from collections import Counter

from tasks.models import AnnotationEvent, Assignment

ACTION_KIND = "action"
ACTION_WHATS = ("key", "drag", "click", "draw", "accept", "carry", "class", "accept_track", "reject_track")


def action_counts(assignment: Assignment) -> Counter:
    """How many actions of each kind (``data.what``) the assignment's annotator made."""
    rows = AnnotationEvent.objects.filter(assignment=assignment, kind=ACTION_KIND).values_list("data", flat=True)
    return Counter(str((d or {}).get("what", "?")) for d in rows)


def actions_per_object(assignment: Assignment, boxes) -> dict:
    """Actions and objects of one assignment: {"actions", "objects", "per_object" (None without
    objects), "by_what" ({what: count})}; ``boxes`` are its live boxes (as QA scores them)."""
    counts = action_counts(assignment)
    actions, objects = sum(counts.values()), len(boxes)
    return {"actions": actions, "objects": objects, "per_object": actions / objects if objects else None,
            "by_what": dict(sorted(counts.items()))}
