"""What the worker decided about the task's track proposals (the ``auto`` tool), from the events the tool records.

The tool records one event per decision and per undo of one (``data.track_key`` names the track):
``track_accept`` (its boxes written on the track's frames: ``data.track_id``, ``data.frames``),
``track_reject`` (hidden) and ``track_reopen`` (undecided again: the decision was undone). The newest
event of a track is its decision, so a reload, another tab or a reviewer sees what the tool showed.
"""

from __future__ import annotations

from sane.errors import InputError
from tasks.actions.annotation.assignment import frame_indices, tool_features
from tasks.models import AnnotationEvent, Assignment

TRACK_EVENT_KINDS = ("track_accept", "track_reject", "track_reopen")
DECISIONS = {"track_accept": "accepted", "track_reject": "rejected", "track_reopen": None}


def _int(value, name: str, kind: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise InputError(f"a {kind} event's data.{name} must be an integer >= {low}, got {value!r}")
    return value


def clean_track_event(assignment: Assignment, kind: str, data: dict) -> None:
    """InputError unless ``data`` is a valid decision about a track proposal of an assignment that shows them."""
    if "tracks" not in tool_features(assignment):
        raise InputError(f"{kind} events need the track proposals (the tracks feature); this assignment's "
                         f"tool configuration is {assignment.tool_config!r}")
    _int(data.get("track_key"), "track_key", kind, low=-(2 ** 31))
    if kind != "track_accept":
        return
    _int(data.get("track_id"), "track_id", kind)
    frames = data.get("frames")
    indices = frame_indices(assignment)
    if not isinstance(frames, list) or not frames or len(frames) > len(indices):
        raise InputError(f"a track_accept event's data.frames must list the frames written (1 to {len(indices)}), "
                         f"got {frames!r}")
    for f in frames:
        _int(f, "frames[]", kind)
        if not indices[0] <= f <= indices[-1]:
            raise InputError(f"a track_accept event's frame {f} is not part of this assignment "
                             f"(frames {indices[0]}-{indices[-1]})")


def track_decisions(assignment: Assignment) -> dict[int, dict]:
    """``{track_key: {"decision": "accepted" | "rejected", "track_id": int | None}}`` from the newest
    decision event of each track (in the order the tool sent them); undecided tracks are left out."""
    out: dict[int, dict] = {}
    rows = (AnnotationEvent.objects.filter(assignment=assignment, kind__in=TRACK_EVENT_KINDS)
            .order_by("pk").values_list("kind", "data"))
    for kind, data in rows:
        key = (data or {}).get("track_key")
        if not isinstance(key, int) or isinstance(key, bool):
            continue
        decision = DECISIONS[kind]
        if decision is None:
            out.pop(key, None)
        else:
            out[key] = {"decision": decision, "track_id": data.get("track_id") if decision == "accepted" else None}
    return out


def with_decisions(assignment: Assignment, tracks: list[dict]) -> list[dict]:
    """The track proposals answer with each track's ``decision`` (null while undecided) and ``track_id``
    (the boxes' track id once accepted)."""
    decided = track_decisions(assignment)
    return [{**t, "decision": decided.get(t["key"], {}).get("decision"),
             "track_id": decided.get(t["key"], {}).get("track_id")} for t in tracks]
