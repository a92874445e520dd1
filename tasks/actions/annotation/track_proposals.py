"""The task's track proposals: whole tracks pre-labelled offboard (``sane.autolabel``), for the ``auto`` tool.

The precompute stores each refined track's boxes as ``Proposal.Kind.TRACK`` rows (one per frame,
``track_key`` the track, ``score`` its confidence). The tool receives them grouped by track, the
doubtful (least confident) first, restricted to the task's frames, and only those whose confidence
reaches the score under which the tool hides a proposal (the caller's ``min_confidence``, the
project's ``tasks.actions.precompute.min_shown_score``: the linker keeps every stray detection as a
short track of no confidence), with the task's decoys among them (``tasks.prelabels``): accepting
one writes its boxes on all of them in one action.
"""

from __future__ import annotations

from tasks.actions.annotation.assignment import require_feature
from tasks.models import Assignment
from tasks.prelabels import task_tracks


def track_proposals(assignment: Assignment, min_confidence: float = 0.0) -> list[dict]:
    """The task's track proposals, doubtful first: ``[{key, class_name, confidence, frames: [{frame,
    box, point_count}]}]`` (frames in order; ``class_name`` None where the project's ontology lacks it).
    Nothing tells a decoy from a track."""
    require_feature(assignment, "tracks")
    tracks = task_tracks(assignment.task, min_confidence)
    return [{k: v for k, v in t.items() if k != "decoy"} for t in tracks]
