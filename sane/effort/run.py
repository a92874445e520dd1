"""The offline driver: the simulated annotator on engine scenes, the engine itself giving the assists.

For every scene, frame by frame (frames with points, in order) and for each configuration, every
scored object (the shared protocol: Car, Van, Truck, Pedestrian, Cyclist with >= min_points
points) is annotated by ``sane.effort.policy.annotate_object``, nearest first. The assists come
from the engine as the platform computes them:

- one-click: ``sane.oneclick.one_click`` at the protocol's simulated click (``sane.metrics``) on a
  context built once per frame (geometric segmenter);
- carry: on the frame change, the configuration's strongest tracker (``best_tracker``: copy,
  motion or guided) carries every box of the previous frame at once, with the tracks' earlier
  boxes as history and the frames' poses and times, as the platform's ``track_to_next`` does;
- proposals (``full``): ``sane.proposals.propose_frame`` scored by the default learned scorer,
  showing what the tool shows (score >= MIN_SHOWN_SCORE, >= 40 points, not under a box already
  on the frame).

What is computed per frame is shared by every configuration (one context, one set of proposals,
one one-click per object, one seen box per object: the configurations face the same perception
draw and, where they act alike, the same hand noise). Details this module decides:

- Only scored objects are annotated; a track that drops out of the protocol in a frame (too few
  points) loses its box there, as if the worker deleted it, and comes back as a new object.
- ``has_previous``: the track had a final box on the previous frame with points (one-frame
  folders: boxes have no track, so every object is a one-frame track).
- A record's ``iou`` is the final box against the REFERENCE, not the seen box; ``flipped`` says
  its heading points more than 90 degrees off the reference's (BEV IoU, the stopping rule, does
  not see the front, so nobody turns such a box round).
- The tool's last class (what a drawn box gets) starts as Car and follows every created box and
  every class key, as static/annotate/app.js does; carrying a box does not change it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import wrap_yaw
from sane.configurations import CONFIGURATIONS, best_tracker, features_of
from sane.effort.correct import DEFAULT_BUDGET, DEFAULT_TARGET
from sane.effort.costs import Clock
from sane.effort.policy import annotate_object, perceive
from sane.effort.profiles import get_profile
from sane.errors import InputError
from sane.iou import bev_iou, boxes_overlap
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import build_context, one_click
from sane.proposals import MIN_SHOWN_SCORE, get_scorer, propose_frame
from sane.tracking import Observation, TrackingParams, track_next_frame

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
    seen: np.ndarray
    click: np.ndarray | None
    range_m: float
    points: int


class FrameAssists:
    """One frame's assists, computed once and shared by every configuration."""

    def __init__(self, frame, seed_key, profile, min_points: int, want_proposals: bool):
        self.frame = frame
        self.points = frame.points
        self.pose = frame.pose
        self.time = _frame_time(frame)
        lab = frame.labels
        keep, inside = scored_objects(self.points, lab.boxes, lab.classes, min_points)
        objs = []
        for m in keep:
            ref = np.asarray(lab.boxes[m], dtype=np.float64)
            rng = np.random.default_rng([*seed_key, int(m)])
            track = int(lab.track_ids[m]) if len(lab.track_ids) else -1
            objs.append(_Object(int(m), track, lab.classes[m], ref, perceive(ref, profile, rng),
                                simulated_click(self.points, ref, inside[:, m]),
                                float(np.hypot(ref[0], ref[1])), int(inside[:, m].sum())))
        self.objects = sorted(objs, key=lambda o: (o.range_m, o.m))  # nearest first
        self._context = None
        self._clicks: dict[int, object] = {}
        self.proposals = self.proposal_classes = None
        if want_proposals:
            prop = propose_frame(self.points, scorer=get_scorer())
            shown = (prop.scores >= MIN_SHOWN_SCORE) & (prop.point_counts >= SHOWN_MIN_POINTS)
            self.proposals = prop.boxes[shown]
            self.proposal_classes = [c for c, s in zip(prop.classes, shown) if s]

    def one_click(self, obj: _Object):
        """The engine's one-click at the object's simulated click (cached: every config clicks alike)."""
        if obj.m not in self._clicks:
            if self._context is None:
                self._context = build_context(self.points)
            res = one_click(self._context, obj.click)
            self._clicks[obj.m] = (res.box, res.class_name) if res.ok else None
        return self._clicks[obj.m]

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


def _carry(state: _ConfigState, prev: FrameAssists, cur: FrameAssists, params) -> dict:
    """Every final box of the previous frame carried here by the configuration's tracker."""
    tracks = sorted(state.final)
    if not tracks:
        return {}
    boxes = np.array([state.final[t] for t in tracks])
    hist = [state.history.get(t, []) for t in tracks]
    out = track_next_frame(boxes, hist, cur.points, prev.pose, cur.pose, params,
                           method=best_tracker(state.features), time_prev=prev.time, time_next=cur.time)
    for t, b in zip(tracks, boxes):  # the previous frame's final boxes join the histories
        state.history.setdefault(t, []).append(Observation(b, prev.time, prev.pose))
        del state.history[t][:-params.max_history]
    return dict(zip(tracks, out))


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
        "seconds": trace.seconds, "kinds": kinds, "reached": trace.reached, "iou_seen": trace.iou_seen,
        "iou": float(bev_iou(trace.box, obj.ref)),
        "flipped": bool(abs(float(wrap_yaw(trace.box[6] - obj.ref[6]))) > np.pi / 2),
        "start_iou_seen": float(bev_iou(start, obj.seen)) if start is not None else 0.0,
        "gap": gap, "age": age,
    }


def _annotate_frame(state, scene, prev, cur, params, rng_key, target, budget, profile) -> list[dict]:
    carried = _carry(state, prev, cur, params) if prev is not None else {}
    if prev is not None:
        state.frame_changes += 1
    gap = int(cur.frame.index - prev.frame.index) if prev is not None else 0
    here = list(carried.values())  # the frame change put every carried box on the frame
    final, age, records = {}, {}, []
    for obj in cur.objects:
        previous = state.final.get(obj.track) if obj.track >= 0 else None
        props, prop_cls = _shown(cur, here) if "proposals" in state.features else (None, None)
        trace = annotate_object(
            state.features, obj.seen, cls=obj.cls, previous_box=previous, proposals=props,
            proposal_classes=prop_cls, click=obj.click,
            oneclick_fn=(lambda _c, o=obj: cur.one_click(o)) if "oneclick" in state.features else None,
            carry_fn=(lambda t=obj.track: carried.get(t)) if previous is not None else None,
            profile=profile, rng=np.random.default_rng([*rng_key, obj.m]), target=target, budget=budget,
            last_class=state.last_class, clock=state.clock,
        )
        if trace.assist != "carry" or any(s.op == "class" for s in trace.steps):
            state.last_class = trace.class_name or state.last_class  # creating or classing sets it
        n_before = state.age.get(obj.track, 0) if previous is not None else 0
        records.append(_record(state, scene, cur, obj, trace, gap if previous is not None else 0, n_before))
        if trace.assist != "carry":
            here.append(trace.box)
        if obj.track >= 0:
            final[obj.track] = trace.box
            age[obj.track] = n_before + 1
    _share_the_carry_key(records)
    state.history = {t: h for t, h in state.history.items() if t in final}
    state.final, state.age = final, age
    return records


def _share_the_carry_key(records: list[dict]) -> None:
    """``tool_actions``: the actions as the tool records them (``tasks.effort``, Table 2). The frame
    change's carry key is one action for every box it carried, so each carried object counts its
    share of it; selecting the carried box (the policy's per-object carry step, 0.28 s of Tab) is
    not an action the tool records. ``actions`` stays the policy's own count."""
    carried = [r for r in records if r["kinds"].get("carry")]
    for r in records:
        n = r["kinds"].get("carry", 0)
        r["tool_actions"] = r["actions"] - n + (1.0 / len(carried) if n else 0.0)


def effort_records(scenes, configurations=None, *, profile="skilled", seed: int = 0,
                   target: float = DEFAULT_TARGET, min_points: int = 20, budget: int = DEFAULT_BUDGET,
                   params: TrackingParams | None = None) -> tuple[list[dict], dict]:
    """Per-object records of every configuration over ``scenes``, and per-configuration frame changes."""
    names = list(configurations or CONFIGURATIONS)
    feats = {n: features_of(n) for n in names}
    prof = get_profile(profile)
    params = params or TrackingParams()
    want_proposals = any("proposals" in f for f in feats.values())
    records: list[dict] = []
    frame_changes = dict.fromkeys(names, 0)
    for si, scene in enumerate(scenes):
        states = [_ConfigState(n, feats[n], Clock(prof)) for n in names]
        prev = None
        for k, frame in enumerate(f for f in scene.frames if _has_points(f)):
            cur = FrameAssists(frame, (seed, 0, si, k), prof, min_points, want_proposals)
            for state in states:
                records += _annotate_frame(state, scene, prev, cur, params, (seed, 1, si, k), target, budget, prof)
            if prev is not None:
                prev.release()
            prev = cur
        if prev is not None:
            prev.release()
        for state in states:
            frame_changes[state.name] += state.frame_changes
    return records, frame_changes
