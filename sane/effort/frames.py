"""One frame's assists and one configuration's state, shared by both passes of the offline driver."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import points_in_box, wrap_yaw
from sane.effort.costs import Clock
from sane.effort.perception import Belief, belief_rng, believe
from sane.errors import InputError
from sane.iou import bev_iou, boxes_overlap
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import build_context, image_click, one_click
from sane.oneclick.image_click import aim_pixel
from sane.payload import shown_positions
from sane.proposals import MIN_SHOWN_SCORE, get_scorer, propose_frame

FRAME_PERIOD = 0.1  # s: KITTI's 10 Hz, when frames carry no timestamps
SHOWN_MIN_POINTS = 40  # static/annotate/proposals.js PROPOSAL_MIN_POINTS
INITIAL_CLASS = "Car"  # the tool's first "last class" (static/annotate/app.js: Car when the ontology has it)


def _has_points(frame) -> bool:
    try:
        return frame.points.shape[0] > 0
    except (OSError, InputError):
        return False


def _frame_time(frame) -> float:
    return float(frame.timestamp) if frame.timestamp is not None else frame.index * FRAME_PERIOD


@dataclass
class _Object:
    m: int  # index into the frame's labels
    track: int  # -1: a one-frame track
    cls: str
    ref: np.ndarray
    seen: np.ndarray  # what the annotator believes, the box
    belief: Belief  # and how sure they are of it
    click: np.ndarray | None
    range_m: float
    points: int


class FrameAssists:
    """One frame's assists, computed once and shared by every configuration."""

    def __init__(self, frame, seed_key, profile, min_points: int, want_proposals: bool,
                 image_click: bool = False):
        self.frame = frame
        # image click (opt-in): the frame's cameras; a frame without images clicks in the points
        self.cameras = [im.camera for im in getattr(frame, "images", [])] if image_click else []
        self._image_clicks: dict[int, dict] = {}
        self.pose = frame.pose
        self.time = _frame_time(frame)
        lab = frame.labels
        keep, inside = scored_objects(self.points, lab.boxes, lab.classes, min_points)
        # the person reads the points the browser shows (the payload's 5 mm steps)
        shown = shown_positions(self.points[:, :3]) if len(keep) else np.zeros((0, 3), dtype=np.float32)
        objs = []
        for m in keep:
            ref = np.asarray(lab.boxes[m], dtype=np.float64)
            rng = np.random.default_rng([*seed_key, int(m)])
            track = int(lab.track_ids[m]) if len(lab.track_ids) else -1
            belief = believe(ref, shown[points_in_box(shown, ref)], lab.classes[m], profile, rng,
                             belief_rng(seed_key, track, int(m)))
            objs.append(_Object(int(m), track, lab.classes[m], ref, belief.box, belief,
                                simulated_click(self.points, ref, inside[:, m]),
                                float(np.hypot(ref[0], ref[1])), int(inside[:, m].sum())))
        self.objects = sorted(objs, key=lambda o: (o.range_m, o.m))  # nearest first
        self._context = None
        self._clicks: dict[int, object] = {}
        self.proposals = self.proposal_classes = None
        self.tracks = {o.track for o in self.objects if o.track >= 0}
        if want_proposals:
            prop = propose_frame(self.points, scorer=get_scorer())
            shown = (prop.scores >= MIN_SHOWN_SCORE) & (prop.point_counts >= SHOWN_MIN_POINTS)
            self.proposals = prop.boxes[shown]
            self.proposal_classes = [c for c, s in zip(prop.classes, shown) if s]

    @property
    def points(self) -> np.ndarray:
        """The frame's points (read again from the source after ``release``)."""
        return self.frame.points

    def one_click(self, obj: _Object):
        """The engine's one-click at the object's simulated click (cached: every config clicks alike)."""
        if obj.m not in self._clicks:
            if self._context is None:
                self._context = build_context(self.points)
            res = one_click(self._context, obj.click)
            self._clicks[obj.m] = (res.box, res.class_name) if res.ok else None
        return self._clicks[obj.m]

    def _context_built(self):
        if self._context is None:
            self._context = build_context(self.points)
        return self._context

    def image_fn(self, obj: _Object):
        """The policy's ``image_click_fn`` for the object: None when no camera of the frame sees
        what the annotator sees (``obj.seen``); else a click in the camera that sees most of it, at
        its projected centre, or where its visible part shows when something nearer hides the
        centre (``sane.oneclick.image_click.aim_pixel``). Cached, as ``one_click``."""
        seen = [float(c.sees(obj.seen[None])[0]) for c in self.cameras]
        if not seen or max(seen) <= 0.0:
            return None
        camera = self.cameras[int(np.argmax(seen))]

        def click():
            if obj.m not in self._image_clicks:
                ctx = self._context_built()
                pixel = aim_pixel(ctx, camera, obj.seen)
                if pixel is None:  # nothing of it shows in the points: the centre, as seen
                    (pixel,), _ = camera.project_points(obj.seen[None, :3])
                res = image_click(ctx, camera, *pixel)
                self._image_clicks[obj.m] = {"ok": res.ok, "box": res.box, "class_name": res.class_name,
                                             "click": res.diagnostics.get("click")}
            return self._image_clicks[obj.m]
        return click

    def release(self) -> None:
        self._context = None
        self.frame.drop_points()


@dataclass
class _ConfigState:
    """What one configuration's annotator has done so far in a scene."""

    name: str
    features: tuple
    clock: Clock
    final: dict = field(default_factory=dict)  # track -> final box on the previous frame
    history: dict = field(default_factory=dict)  # track -> [Observation] before the previous frame
    age: dict = field(default_factory=dict)  # track -> frames it has had a box in a row
    last_class: str | None = INITIAL_CLASS
    frame_changes: int = 0
    shown: object = None  # the auto tool's track proposals (sane.effort.autotracks.ShownTracks), else None
    owed_seconds: float = 0.0  # rejecting false tracks, not yet charged to any object
    owed_actions: float = 0.0


def _shown(assists: FrameAssists, boxes_here: list) -> tuple:
    """Proposals the tool shows now: those under no box of the frame."""
    props = assists.proposals
    if props is None or not len(props):
        return props, assists.proposal_classes
    if boxes_here:
        free = ~boxes_overlap(props, np.array(boxes_here)).any(axis=1)
        return props[free], [c for c, f in zip(assists.proposal_classes, free) if f]
    return props, assists.proposal_classes


def _record(state, scene, assists, obj, trace, gap, age) -> dict:
    kinds: dict[str, int] = {}
    for s in trace.steps:
        kinds[s.kind] = kinds.get(s.kind, 0) + 1
    start = next((s.box for s in trace.steps if s.box is not None), None)
    return {
        "config": state.name, "scene": scene.scene_id, "frame": assists.frame.frame_id,
        "track": obj.track, "class": obj.cls, "range": obj.range_m, "points": obj.points,
        "assist": trace.assist, "failed": list(trace.failed), "actions": trace.actions,
        "seconds": trace.seconds, "looking": trace.looking, "kinds": kinds, "reached": trace.reached,
        "iou_seen": trace.iou_seen,
        "iou": float(bev_iou(trace.box, obj.ref)),
        "flipped": bool(abs(float(wrap_yaw(trace.box[6] - obj.ref[6]))) > np.pi / 2),
        "start_iou_seen": float(bev_iou(start, obj.seen)) if start is not None else 0.0,
        "gap": gap, "age": age,
    }
