"""A simulated worker's eyes: the reference boxes, straight from the database, read from the points.

The reference boxes never travel through the API (no answer of it holds them); the simulation reads
them here, as a person would see the objects in the points. Per frame:

- the frame's ``ReferenceBox`` rows in their stored order (the scene's label order: row m is label m);
- the objects scored by the shared protocol (``sane.metrics.scored_objects``: Car, Van, Truck,
  Pedestrian, Cyclist with at least ``MIN_POINTS`` points) over the points the worker downloaded
  (the API's payload, decoded with ``sane.payload``), and each one's simulated click
  (``sane.metrics.simulated_click``, over the same points);
- what the worker believes of each: ``sane.effort.perception.believe`` over its points (those the
  payload holds inside the reference box: what the browser shows) with the profile.

Seeds follow the offline driver (``sane.effort.run``) so both runs of the policy draw alike: object m
of frame k of the scene at position s is seen with ``default_rng([seed, 0, s, k, m])`` and annotated
with ``default_rng([seed, 1, s, k, m])``. k is the frame's index in the scene (the offline driver's
position among frames with points: the same for imported scenes, whose frames all have points); s is
the scene's position among its project's scenes (by id).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.effort.perception import Belief, belief_rng, believe
from sane.metrics import scored_objects, simulated_click
from tasks.models import Assignment, ReferenceBox, Scene

MIN_POINTS = 20  # the protocol's --min-points default


@dataclass
class SeenObject:
    m: int  # index among the frame's reference boxes (and the scene's labels)
    track: int  # the reference track (-1: none)
    cls: str
    ref: np.ndarray  # (7,) never sent anywhere; kept for the offline comparison
    seen: np.ndarray  # (7,) what the worker believes, the box
    belief: Belief  # and how sure they are of it
    click: np.ndarray | None
    range_m: float
    points: int


class Eyes:
    """What one worker (``seed``, ``profile``) sees on the frames of one assignment."""

    def __init__(self, assignment_id: int, seed: int, profile, min_points: int = MIN_POINTS):
        assignment = Assignment.objects.select_related("task__scene").get(pk=assignment_id)
        scene = assignment.task.scene
        self.scene_position = Scene.objects.filter(project_id=scene.project_id, pk__lt=scene.pk).count()
        self.scene_id = scene.pk
        self.seed = int(seed)
        self.profile = profile
        self.min_points = int(min_points)

    def key(self, frame_index: int, m: int, stream: int) -> list[int]:
        return [self.seed, stream, self.scene_position, int(frame_index), int(m)]

    def rng(self, frame_index: int, m: int) -> np.random.Generator:
        """The hand's noise for object m of the frame (the policy's ``rng``)."""
        return np.random.default_rng(self.key(frame_index, m, 1))

    def reference_boxes(self, frame_index: int) -> np.ndarray:
        """(M, 7) every reference box of the frame, scored or not (what the worker knows is there)."""
        rows = ReferenceBox.objects.filter(frame__scene_id=self.scene_id, frame__index=frame_index).order_by("id")
        return np.array([r.as_array() for r in rows], dtype=np.float64).reshape(-1, 7)

    def objects(self, frame_index: int, points: np.ndarray) -> list[SeenObject]:
        """The frame's scored objects as the worker sees them, nearest first (as ``sane.effort.run``)."""
        rows = list(ReferenceBox.objects.filter(frame__scene_id=self.scene_id, frame__index=frame_index)
                    .order_by("id"))
        if not rows:
            return []
        boxes = np.array([r.as_array() for r in rows], dtype=np.float64).reshape(-1, 7)
        classes = [r.class_name for r in rows]
        keep, inside = scored_objects(points, boxes, classes, self.min_points)
        out = []
        for m in keep:
            ref = boxes[m]
            belief = believe(ref, points[inside[:, m], :3], classes[m], self.profile,
                             np.random.default_rng(self.key(frame_index, m, 0)),
                             belief_rng((self.seed, 0, self.scene_position, int(frame_index)),
                                        int(rows[m].track_id), int(m)))
            out.append(SeenObject(int(m), int(rows[m].track_id), classes[m], ref, belief.box, belief,
                                  simulated_click(points, ref, inside[:, m]), float(np.hypot(ref[0], ref[1])),
                                  int(inside[:, m].sum())))
        return sorted(out, key=lambda o: (o.range_m, o.m))
