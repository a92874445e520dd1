"""Annotation tasks (HITs): a scene split into frame ranges, with gold frames spread over each range
(``pick_gold_frames``: a share of the frames, and more until the gold holds ``MIN_GOLD_OBJECTS`` objects).

Under an active experiment (``tasks.actions.experiments``) each new task wants configurations x
assignments per configuration assignments, else the project's assignments per task.
"""

from __future__ import annotations

import numpy as np
from django.db import transaction
from django.db.models import Count

from sane.qa.confidence import MIN_GOLD_OBJECTS  # a task's gold holds this many objects where it can
from tasks.actions.experiments import active_experiment
from tasks.models import AnnotationTask, ReferenceBox, Scene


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


def pick_gold_frames(scene: Scene, start: int, end: int, share: float, seed: int,
                     min_objects: int = MIN_GOLD_OBJECTS) -> list[int]:
    """Gold frames of the range ``start``-``end``: frames with reference boxes, spread over the range.

    A ``share`` of the range's frames is picked one per stratum (the range cut into equal parts, a random
    frame with references in each), so gold covers the whole task, not a clump of it; then, while the
    gold frames hold fewer than ``min_objects`` reference boxes, more frames are added — the one farthest
    from the gold frames first — so a worker's gold score rests on enough objects (gold frames are frames
    the worker annotates anyway: more of them costs the worker nothing). ``share`` 0 turns gold off.
    """
    counts = dict(scene.frames.filter(index__gte=start, index__lte=end, reference_boxes__isnull=False)
                  .values("index").annotate(n=Count("reference_boxes")).values_list("index", "n"))
    candidates = sorted(counts)
    if not candidates or share <= 0:
        return []
    rng = np.random.default_rng(seed)
    n = min(max(1, int(round(share * (end - start + 1)))), len(candidates))
    edges = np.linspace(start, end + 1, n + 1)
    chosen: list[int] = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        stratum = [i for i in candidates if lo <= i < hi and i not in chosen]
        if stratum:
            chosen.append(int(rng.choice(stratum)))
    left = [i for i in candidates if i not in chosen]
    while left and (len(chosen) < n or sum(counts[i] for i in chosen) < min_objects):
        far = max(left, key=lambda i: (min(abs(i - j) for j in chosen) if chosen else 0, -i))
        chosen.append(far)
        left.remove(far)
    return sorted(chosen)


def gold_objects(scene: Scene, frames) -> int:
    """Reference boxes on ``frames`` of the scene: what a task's gold scores are over."""
    return ReferenceBox.objects.filter(frame__scene=scene, frame__index__in=list(frames)).count()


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
