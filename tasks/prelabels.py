"""What pre-labels a task's workers are shown, read side: the track proposals, the decoys, all proposals.

The tool's ``track-proposals/`` answer (``tasks.actions.annotation.track_proposals``) and QA
(``tasks.qa``: which boxes are a pre-label taken as it came, ``sane.qa.prelabels``) read the same
function, so QA judges exactly what the tool showed.

A task with gold frames gets one decoy track per gold frame (``sane.autolabel.decoy``: a car-sized
box on bare ground), listed among the others at their median confidence: a worker who checks
rejects it, one who accepts everything keeps a box the gold frame's references do not confirm.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from sane.autolabel.decoy import DECOY_CLASS, decoy_box
from tasks.models import AnnotationTask, Frame, Proposal

DECOY_SEED = 7919  # with the task's id: the decoy's spot


def newest_version(scene, kind: str | None = None) -> str | None:
    """The model version of the scene's newest proposals (of ``kind``), or None before any."""
    rows = Proposal.objects.filter(frame__scene=scene)
    if kind is not None:
        rows = rows.filter(kind=kind)
    return rows.order_by("-id").values_list("model_version", flat=True).first()


def task_tracks(task: AnnotationTask, min_confidence: float = 0.0, ontology=None) -> list[dict]:
    """The task's track proposals with confidence >= ``min_confidence`` and its decoys, doubtful
    first: ``[{key, class_name, confidence, frames: [{frame, box, point_count}]}]``."""
    scene = task.scene
    version = newest_version(scene, Proposal.Kind.TRACK)
    if version is None:
        return []
    ontology = set(scene.project.ontology or []) if ontology is None else set(ontology)
    rows = (Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version,
                                    frame__index__gte=task.frame_start, frame__index__lte=task.frame_end,
                                    score__gte=float(min_confidence))
            .select_related("frame").order_by("track_key", "frame__index"))
    heads: dict[int, dict] = {}
    frames = defaultdict(list)
    for p in rows:
        key = int(p.track_key)
        if key not in heads:
            heads[key] = {"key": key, "class_name": p.class_name if p.class_name in ontology else None,
                          "confidence": round(float(p.score), 4)}
        frames[key].append({"frame": p.frame.index, "box": [float(v) for v in p.as_array()],
                            "point_count": p.point_count})
    tracks = [{**heads[k], "frames": frames[k]} for k in heads]
    last_key = (Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version)
                .order_by("-track_key").values_list("track_key", flat=True).first())
    tracks += decoy_tracks(task, tracks, ontology, int(last_key or 0) + 1)
    tracks.sort(key=lambda t: (t["confidence"], t["key"]))
    return tracks


def decoy_tracks(task: AnnotationTask, tracks: list[dict], ontology, next_key: int) -> list[dict]:
    """One one-frame decoy track per gold frame of the task that has a free spot (none without gold
    frames or without real tracks to hide among), keyed from ``next_key`` on (past the scene's tracks)."""
    gold = sorted(int(i) for i in (task.gold_frames or []) if task.frame_start <= int(i) <= task.frame_end)
    if not gold or not tracks:
        return []
    confidence = round(float(np.median([t["confidence"] for t in tracks])), 4)
    out = []
    for frame in Frame.objects.filter(scene_id=task.scene_id, index__in=gold).order_by("index"):
        box = decoy_box(frame.load_points(), seed=DECOY_SEED * 100003 + task.pk * 131 + frame.index)
        if box is None:
            continue
        out.append({"key": next_key + len(out), "class_name": DECOY_CLASS if DECOY_CLASS in ontology else None,
                    "confidence": confidence, "decoy": True,
                    "frames": [{"frame": frame.index, "box": [float(v) for v in box], "point_count": 0}]})
    return out


def shown_prelabels(task: AnnotationTask) -> dict[int, list]:
    """Every pre-label box a worker of the task could have taken as it came, by frame index:
    ``[(key, (7,) box)]`` with key ``("proposal", id)`` for the newest per-frame and track proposals
    and ``("decoy", track key)`` for the decoys (``sane.qa.prelabels.prelabel_marks``' input)."""
    out: dict[int, list] = defaultdict(list)
    version = newest_version(task.scene)
    if version is not None:
        rows = Proposal.objects.filter(frame__scene=task.scene, model_version=version,
                                       frame__index__gte=task.frame_start, frame__index__lte=task.frame_end)
        for p in rows.select_related("frame"):
            out[p.frame.index].append((("proposal", p.pk), p.as_array()))
    for t in task_tracks(task):
        if t.get("decoy"):
            for f in t["frames"]:
                out[f["frame"]].append((("decoy", t["key"]), np.asarray(f["box"], dtype=np.float64)))
    return dict(out)
