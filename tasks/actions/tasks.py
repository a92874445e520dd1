"""Annotation tasks (HITs): a scene split into frame ranges, with gold frames mixed in.

Under an active experiment (``tasks.actions.experiments``) each new task wants configurations x
assignments per configuration assignments, else the project's assignments per task.
"""

from __future__ import annotations

import numpy as np
from django.db import transaction

from tasks.actions.experiments import active_experiment
from tasks.models import AnnotationTask, Scene


def split_ranges(frame_count: int, size: int) -> list[tuple[int, int]]:
    """Consecutive inclusive ranges of ``size`` frames; a short tail joins the previous range."""
    if frame_count <= 0:
        return []
    size = max(1, int(size))
    starts = list(range(0, frame_count, size))
    ranges = [(s, min(s + size, frame_count) - 1) for s in starts]
    if len(ranges) > 1 and ranges[-1][1] - ranges[-1][0] + 1 < size / 2:
        last = ranges.pop()
        ranges[-1] = (ranges[-1][0], last[1])
    return ranges


def pick_gold_frames(scene: Scene, start: int, end: int, share: float, seed: int) -> list[int]:
    """Frames with reference boxes, a ``share`` of the range at random (at least one when any exist)."""
    candidates = sorted(set(scene.frames.filter(index__gte=start, index__lte=end, reference_boxes__isnull=False)
                            .values_list("index", flat=True)))
    if not candidates or share <= 0:
        return []
    n = max(1, int(round(share * (end - start + 1))))
    rng = np.random.default_rng(seed)
    return sorted(int(i) for i in rng.choice(candidates, size=min(n, len(candidates)), replace=False))


@transaction.atomic
def create_tasks_for_scene(scene: Scene, size: int | None = None) -> list[AnnotationTask]:
    """Tasks covering the scene; ranges that already have a task are left as they are."""
    project = scene.project
    experiment = active_experiment(project)
    wanted = experiment.assignments_wanted if experiment is not None else project.assignments_per_task
    made = []
    for start, end in split_ranges(scene.frame_count, size or project.frames_per_task):
        task, created = AnnotationTask.objects.get_or_create(
            scene=scene, frame_start=start, frame_end=end,
            defaults={"assignments_wanted": wanted,
                      "gold_frames": pick_gold_frames(scene, start, end, project.gold_share,
                                                      seed=scene.pk * 1000 + start)},
        )
        if created:
            made.append(task)
    return made
