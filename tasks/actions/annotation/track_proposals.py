"""The task's track proposals: whole tracks pre-labelled offboard (``sane.autolabel``), for the ``auto`` tool.

The precompute stores each refined track's boxes as ``Proposal.Kind.TRACK`` rows (one per frame,
``track_key`` the track, ``score`` its confidence). The tool receives them grouped by track, the
doubtful (least confident) first, restricted to the task's frames: accepting one writes its boxes on
all of them in one action.
"""

from __future__ import annotations

from collections import defaultdict

from tasks.actions.annotation.assignment import require_feature
from tasks.models import Assignment, Proposal


def newest_track_version(scene) -> str | None:
    """The model version of the scene's newest track proposals, or None before the precompute made any."""
    return (Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK)
            .order_by("-id").values_list("model_version", flat=True).first())


def track_proposals(assignment: Assignment) -> list[dict]:
    """The task's track proposals, doubtful first: ``[{key, class_name, confidence, frames: [{frame,
    box, point_count}]}]`` (frames in order; ``class_name`` None where the project's ontology lacks it)."""
    require_feature(assignment, "tracks")
    task = assignment.task
    scene = task.scene
    version = newest_track_version(scene)
    if version is None:
        return []
    ontology = set(scene.project.ontology or [])
    rows = (Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version,
                                    frame__index__gte=task.frame_start, frame__index__lte=task.frame_end)
            .select_related("frame").order_by("track_key", "frame__index"))
    grouped: dict[int, dict] = {}
    frames = defaultdict(list)
    for p in rows:
        key = int(p.track_key)
        if key not in grouped:
            grouped[key] = {"key": key, "class_name": p.class_name if p.class_name in ontology else None,
                            "confidence": round(float(p.score), 4)}
        frames[key].append({"frame": p.frame.index, "box": [float(v) for v in p.as_array()],
                            "point_count": p.point_count})
    tracks = [{**grouped[k], "frames": frames[k]} for k in grouped]
    tracks.sort(key=lambda t: (t["confidence"], t["key"]))
    return tracks
