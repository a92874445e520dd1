"""A project's training data: its accepted labels as engine frames, split into frames that train and
frames held back to judge the models on.

Labels are what a reviewer accepted (the export's rule: every frame of a task with a review
result, an empty frame meaning "no object here"), plus, when the project allows it
(``train_on_references``), the imported reference boxes of frames no reviewed task covers. Every
gold frame is held back, labelled with its reference boxes (the truth the workers are scored on);
of the other frames, ``sane.segmentation.holdout.held_back`` holds back a stable share by key
(``SCENE_SOURCE_KEY/FRAME_ID``), so a frame never moves between the sets as the project grows.
A frame keeps its imported camera-2 calibration: it then trains only inside that camera's view
(one without, a JSON scene labelled on the platform, trains all around).

The export's rule and calibration reader (``tasks.export``) are not imported: tasks.export imports
tasks.actions, which may not import it back (the import contracts forbid loops between siblings).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from sane.errors import InputError
from sane.scene import Calibration, Labels
from sane.scene import Frame as EngineFrame
from sane.segmentation.holdout import held_back
from tasks.actions.frames import load_frame_points
from tasks.models import AnnotationTask, Frame, Project, ReferenceBox
from tasks.qa import gold_frames, reviewed_tasks

ACCEPTED, REFERENCE, GOLD = "accepted", "reference", "gold"


@dataclass
class TrainingData:
    """Engine frames that train, engine frames held back, and what they are (JSON-able)."""

    train: list[EngineFrame] = field(default_factory=list)
    heldback: list[EngineFrame] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    @property
    def selection(self) -> dict:
        """The frame keys of both sets: what a resumed run trains and is judged on again."""
        return {"train": list(self.summary.get("train", [])), "heldback": list(self.summary.get("heldback", []))}


def frame_key(row: Frame) -> str:
    """The frame's stable name in a project: the scene's content hash and the source's frame id."""
    return f"{row.scene.source_key}/{row.frame_id}"


def _labels(rows: list[tuple]) -> Labels:
    """(box, class, track id) tuples -> engine Labels."""
    boxes = np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, 7)
    return Labels(boxes, [str(r[1]) for r in rows], np.array([int(r[2]) for r in rows], dtype=np.int64))


def camera_calibration(row: Frame) -> Calibration | None:
    """The frame's imported camera-2 calibration (Frame.calib: rect_from_velo, P2, image_size), if any."""
    c = row.calib
    if not c:
        return None
    try:
        rect = np.asarray(c["rect_from_velo"], dtype=np.float64).reshape(4, 4)
        p2 = np.asarray(c["P2"], dtype=np.float64).reshape(3, 4)
        size = tuple(int(v) for v in c.get("image_size") or (1242, 375))
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"frame {row} has a malformed calibration ({exc})") from None
    return Calibration(rect, p2, size)


def engine_frame(row: Frame, labels: Labels) -> EngineFrame:
    """The stored frame as the engine reads it; its points load when first used."""
    return EngineFrame(scene_id=row.scene.source_key, index=row.index, frame_id=row.frame_id,
                       load_points=functools.partial(load_frame_points, row), labels=labels,
                       pose=row.pose_array(), timestamp=row.timestamp, calib=camera_calibration(row),
                       source=row.point_file.name)


def _accepted(project: Project) -> dict[int, tuple[Frame, list]]:
    """frame pk -> (row, accepted boxes) over the reviewed tasks; a later task's range wins where two overlap."""
    out: dict[int, tuple[Frame, list]] = {}
    for scene in project.scenes.order_by("pk"):
        tasks = reviewed_tasks(scene)
        if not tasks:
            continue
        rows = {f.index: f for f in scene.frames.select_related("scene")}
        for task, accepted in tasks:
            by_index: dict[int, list] = {}
            for cb in accepted:
                by_index.setdefault(cb.frame.index, []).append((cb.as_array(), cb.class_name, cb.track_id))
            for index in range(task.frame_start, task.frame_end + 1):
                if index in rows:
                    out[rows[index].pk] = (rows[index], by_index.get(index, []))
    return out


def _references(project: Project) -> dict[int, list]:
    """frame pk -> its reference boxes, for every frame of the project's scenes that has any."""
    out: dict[int, list] = {}
    for r in ReferenceBox.objects.filter(frame__scene__project=project).order_by("frame_id", "pk"):
        out.setdefault(r.frame_id, []).append((r.as_array(), r.class_name, r.track_id))
    return out


def _gold_frame_pks(project: Project) -> set[int]:
    """Every gold frame of the project's tasks, reviewed or not."""
    wanted: dict[int, set[int]] = {}
    for task in AnnotationTask.objects.filter(scene__project=project):
        wanted.setdefault(task.scene_id, set()).update(gold_frames(task))
    pks: set[int] = set()
    for scene_id, indices in wanted.items():
        pks.update(Frame.objects.filter(scene_id=scene_id, index__in=indices).values_list("pk", flat=True))
    return pks


def _labelled(project: Project) -> dict[int, tuple[Frame, list, str]]:
    """frame pk -> (row, boxes, where the labels come from) for every frame a model may learn or be judged on."""
    refs = _references(project)
    gold = _gold_frame_pks(project)
    out = {pk: (row, boxes, ACCEPTED) for pk, (row, boxes) in _accepted(project).items()}
    extra = set(gold) | (set(refs) if project.train_on_references else set())
    extra -= {pk for pk in out if pk not in gold}  # what a reviewer accepted is the frame's label
    if extra:
        rows = Frame.objects.filter(pk__in=extra).select_related("scene")
        for row in rows:
            out[row.pk] = (row, refs.get(row.pk, []), GOLD if row.pk in gold else REFERENCE)
    return out


def _class_counts(frames: list[EngineFrame]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for f in frames:
        for cls in f.labels.classes:
            counts[cls] = counts.get(cls, 0) + 1
    return dict(sorted(counts.items()))


def training_frames(project: Project, selection: dict | None = None) -> TrainingData:
    """The project's labelled frames, split into training and held-back frames (see the module).

    ``selection`` ({"train": keys, "heldback": keys}, a run's ``TrainingData.selection``) keeps an
    earlier split: frames labelled since then are left out, so a resumed run sees the data it started
    on. Raises InputError when nothing is accepted yet, nothing is held back or nothing is left to train.
    """
    labelled = _labelled(project)
    if not any(source != GOLD for _, _, source in labelled.values()):
        raise InputError(f"project {project.name!r} has no accepted labels yet: review its tasks (accept the "
                         "consensus boxes) before training a segmenter")
    by_key: dict[str, tuple[Frame, list, str]] = {}
    for pk in sorted(labelled):
        row, boxes, source = labelled[pk]
        by_key.setdefault(frame_key(row), (row, boxes, source))
    if selection is None:
        open_keys = [k for k, (_, _, source) in by_key.items() if source != GOLD]
        held = held_back(open_keys, float(project.holdback_share), project.holdback_seed)
        held |= {k for k, (_, _, source) in by_key.items() if source == GOLD}
        train_keys = sorted(set(by_key) - held)
        held_keys = sorted(held)
    else:
        train_keys = sorted(k for k in selection.get("train", []) if k in by_key)
        held_keys = sorted(k for k in selection.get("heldback", []) if k in by_key)
    if not held_keys:
        raise InputError(f"project {project.name!r} holds no frame back to judge a model on: set its held-back "
                         "share above 0 or give its tasks gold frames")
    if not train_keys:
        raise InputError(f"project {project.name!r} has no accepted frame left to train on: all "
                         f"{len(held_keys)} labelled frame(s) are held back (gold frames always are)")
    train = [engine_frame(by_key[k][0], _labels(by_key[k][1])) for k in train_keys]
    heldback = [engine_frame(by_key[k][0], _labels(by_key[k][1])) for k in held_keys]
    sources = {k: by_key[k][2] for k in by_key}
    summary = {
        "train_frames": len(train), "heldback_frames": len(heldback),
        "train_boxes": sum(len(f.labels) for f in train), "heldback_boxes": sum(len(f.labels) for f in heldback),
        "gold_frames": sum(sources[k] == GOLD for k in held_keys),
        "reference_frames": sum(sources[k] == REFERENCE for k in train_keys + held_keys),
        "train_classes": _class_counts(train), "heldback_classes": _class_counts(heldback),
        "holdback_share": float(project.holdback_share), "holdback_seed": project.holdback_seed,
        "train_on_references": bool(project.train_on_references),
        "train": train_keys, "heldback": held_keys,
    }
    return TrainingData(train, heldback, summary)
