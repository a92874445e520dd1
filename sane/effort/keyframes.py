"""Keyframe interpolation: a track boxed on its keyframes, K filling the frames between, the fills checked.

Keyframe interpolation (``keyframe_every`` = k, e.g. ``DEFAULT_KEYFRAME_EVERY``; None, the default:
off, the frame-by-frame carry everywhere; ``bench effort --interpolation`` turns it on). Where the
configuration offers it (``interpolation_method``:
the tool's K key comes with the ``motion`` feature, static/annotate/hotkeys.js, and uses the
strongest tracker, tracks.js ``method()``: the motion path alone in ``motion``, refined by the guided
search in ``guided`` and ``full``), the annotator works a track as a skilled CVAT-style user does:

1. Keyframes: every run of consecutive frames in which a track is scored (a "segment"; a track
   that drops out and comes back starts a new one) of at least ``MIN_TRACK_FRAMES`` frames gets
   keyframes on its first frame, every k-th frame after it and its last frame (a shorter one:
   every frame, i.e. the frame-by-frame carry). A rule a worker can follow from the frame strip
   (k and the minimum chosen by measurement: see ``DEFAULT_KEYFRAME_EVERY``, ``MIN_TRACK_FRAMES``).
2. Keyframe pass, frames in order: a segment's first keyframe is a new object (proposal,
   one-click or draw, as today); a later keyframe starts from the previous keyframe's final box
   carried across the gap by the configuration's tracker (``track_next_frame`` from that frame's
   pose and time to this one's, the track's earlier keyframes as history; every box carried from
   the same keyframe frame at once, one shared carry action as today), then the usual class key
   and edits to the target. Then K (one action, kind ``interpolate``): the engine's
   ``interpolate_boxes`` exactly as the platform's ``interpolate/`` calls it for the pair (one
   track, the poses and times of the frames a..b; for ``guided``: the points of the frames
   between, both keyframes' points for the size, and the other tracks' boxes already on the
   frames between as obstacles; ``motion``: the path alone).
3. Check pass, frames in order: each filled box (assist ``interpolate``) is selected (Tab, as a
   carried box) and edited only while its BEV IoU with what the annotator sees is below the target
   (``annotate_object``, the carried box being the fill); a segment whose fills were not all
   edited ends with one Shift+K (kind ``confirm``) on its last filled frame, as the tool marks
   fills until they are touched or confirmed.

The K press belongs to the record of the keyframe it was pressed on. Frame changes: the keyframe
pass visits the J frames that hold a keyframe, jumps back and walks all N frames (J + N - 1 in a
scene with fills; N - 1 otherwise). One-frame folders and one-frame segments have nothing to fill:
their records are the same with or without interpolation. The tool today cannot carry a box over
a gap of frames (``track/`` goes to the adjacent frame only): step 2's carry is what a "carry to
frame b" key would give; without it the worker one-clicks or draws the keyframe.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.configurations import best_tracker
from sane.effort.frames import FrameAssists, _record, _shown
from sane.effort.policy import annotate_object
from sane.effort.steps import Step
from sane.tracking import Observation, interpolate_boxes, track_next_frame

# Keyframes every k frames of a segment (and on its last frame): in effect "box the object where
# it appears and where it leaves, and every 3 s between on longer tracks". Chosen by measuring
# k = 2, 3, 4, 5, 6, 8, 10, 12 on the shared KITTI tracking folder (skilled and crowd; motion,
# guided, full; its tracks are 1-12 frames) and k = 5, 10, 15, 20, 30 on 20- and 30-frame synthetic
# streets (skilled; motion, guided): the whole span (k >= the track's length) needed the fewest (or tied)
# actions in every case but one (KITTI skilled full: k = 10 1.23, span 1.30 actions an object), at a
# mean IoU within 0.013 of the best k; k = 5 cost 0.1-0.3 actions an object more than the span.
# Each K costs an action and each keyframe a carry across the gap, while a fill between two
# keyframes needs about as many edits as a box carried frame by frame. 30 is the longest span
# measured, not an optimum found: fills midway between keyframes farther apart were not tested.
DEFAULT_KEYFRAME_EVERY = 30
# Segments shorter than this are carried frame by frame (every frame a keyframe, no K): K, the
# Shift+K and a carry across the gap are a fixed price per segment that a short one does not earn
# back. Measured with k = 30 for 1 (always), 5, 6, 8, 10 on a 4-frame and a 20-frame synthetic
# street and the KITTI tracking folder (skilled, crowd; motion, guided): always interpolating cost
# the 4-frame street 0.3-0.4 actions an object more than carrying (1.85 against 1.42, guided);
# 5 carries it as before and is among the fewest actions on the others (KITTI guided: 1.14 at 1
# and 5, 1.12 at 6; motion 1.09 at 1 and 5, 1.16 at 6; 20 frames: 1.03 at 5-8, 1.04 at 1 and 10).
MIN_TRACK_FRAMES = 5


def interpolation_method(features) -> str | None:
    """How the tool interpolates for ``features``: "guided" (the path refined by the guided search),
    "motion" (the motion path alone) or None (no K: the tool offers it with the motion feature)."""
    feats = set(features)
    if "motion" not in feats:
        return None
    return "guided" if "guided" in feats else "motion"


def segments(assists: list[FrameAssists]) -> dict:
    """(track, position) -> (first, last) position of the run of consecutive frames (of ``assists``)
    in which the track is scored."""
    out: dict = {}
    for k, a in enumerate(assists):
        for t in a.tracks:
            span = out[(t, k - 1)] if k > 0 and t in assists[k - 1].tracks else [k, k]
            span[1] = k
            out[(t, k)] = span
    return {key: tuple(v) for key, v in out.items()}


def keyframe_before(k: int, first: int, every: int) -> int:
    """The keyframe before position k (> first) of a segment starting at ``first``."""
    return first + ((k - first - 1) // every) * every


def is_keyframe(k: int, first: int, last: int, every: int) -> bool:
    return k in (first, last) or (k - first) % every == 0


@dataclass
class _KeyState:
    """One configuration's keyframe work in a scene (``effort_records`` with interpolation)."""

    method: str
    every: int
    spans: dict
    min_frames: int = 1
    keys: dict = field(default_factory=dict)  # (track, position) -> final keyframe box
    obs: dict = field(default_factory=dict)  # (track, first) -> [Observation] of its final keyframes
    boxes: dict = field(default_factory=dict)  # position -> {track: box} on the frame (keyframes, fills)
    fills: dict = field(default_factory=dict)  # (track, position) -> (filled box, a, b)
    untouched: dict = field(default_factory=dict)  # (track, first) -> some fill was left as it came
    key_frames: set = field(default_factory=set)  # positions that hold a keyframe

    def every_for(self, first: int, last: int) -> int:
        """k for a segment: 1 (every frame a keyframe: the frame-by-frame carry) when it is shorter
        than ``min_frames``."""
        return self.every if last - first + 1 >= self.min_frames else 1


def _gap_carry(state, ks: _KeyState, assists, j: int, params, groups: dict) -> dict:
    """Tracks whose previous keyframe is at position p (``groups``: p -> [(track, first)]) carried
    from there to j by the configuration's tracker, all of one p together."""
    cur, out = assists[j], {}
    for p, members in sorted(groups.items()):
        prev = assists[p]
        boxes = np.array([ks.keys[(t, p)] for t, _ in members])
        hist = [ks.obs.get((t, f), [])[:-1][-params.max_history:] for t, f in members]
        moved = track_next_frame(boxes, hist, cur.points, prev.pose, cur.pose, params,
                                 method=best_tracker(state.features), time_prev=prev.time, time_next=cur.time)
        out.update({t: (b, p) for (t, _), b in zip(members, moved)})
    return out


def _interpolate(ks: _KeyState, assists, track: int, a: int, b: int, params) -> np.ndarray:
    """The engine's fill of ``track`` between keyframes a < b as the platform's ``interpolate/``
    computes it (tasks/actions/annotation/carry.py ``interpolate_track``); (b - a - 1, 7)."""
    frames = assists[a:b + 1]
    poses = [f.pose for f in frames]
    poses = None if any(p is None for p in poses) else poses
    times = [f.time for f in frames]
    points = keyframe_points = obstacles = None
    if ks.method == "guided":
        points = [(lambda f=f: f.points) for f in frames[1:-1]]
        keyframe_points = (frames[0].points, frames[-1].points)
        obstacles = []
        for q in range(a + 1, b):
            other = [box for t, box in ks.boxes.get(q, {}).items() if t != track]
            obstacles.append(np.array(other) if other else None)
    res = interpolate_boxes(ks.keys[(track, a)][None], ks.keys[(track, b)][None], poses, times, points, params,
                            keyframe_points=keyframe_points, obstacles=obstacles, refine=ks.method == "guided")
    for f in frames[1:-1]:
        f.frame.drop_points()
    return res.boxes[1:-1, 0]


def _keyframe_pass(state, ks: _KeyState, scene, assists, j: int, params, rng_key, target, budget,
                   profile) -> list[dict]:
    """Position j of the keyframe pass: its keyframe objects annotated, then K for each pair ending here."""
    cur = assists[j]
    todo, groups = [], {}
    for obj in cur.objects:
        if obj.track < 0:
            todo.append((obj, None, None))
            continue
        first, last = ks.spans[(obj.track, j)]
        every = ks.every_for(first, last)
        if not is_keyframe(j, first, last, every):
            continue
        p = keyframe_before(j, first, every) if j > first else None
        todo.append((obj, first, p))
        if p is not None:
            groups.setdefault(p, []).append((obj.track, first))
    if not todo:
        return []
    ks.key_frames.add(j)
    carried = _gap_carry(state, ks, assists, j, params, groups) if groups else {}
    here = [b for b, _ in carried.values()]
    records = []
    for i, (obj, first, p) in enumerate(todo):
        previous = ks.keys[(obj.track, p)] if p is not None else None
        props, prop_cls = _shown(cur, here) if "proposals" in state.features else (None, None)
        trace = annotate_object(
            state.features, obj.belief, cls=obj.cls, previous_box=previous, proposals=props,
            proposal_classes=prop_cls, click=obj.click,
            oneclick_fn=(lambda _c, o=obj: cur.one_click(o)) if "oneclick" in state.features else None,
            image_click_fn=cur.image_fn(obj) if "oneclick" in state.features else None,
            carry_fn=(lambda t=obj.track: carried.get(t, (None,))[0]) if previous is not None else None,
            profile=profile, rng=np.random.default_rng([*rng_key, obj.m]), target=target, budget=budget,
            last_class=state.last_class, clock=state.clock, search=(len(cur.objects), len(todo) - i),
        )
        if trace.assist != "carry" or any(s.op == "class" for s in trace.steps):
            state.last_class = trace.class_name or state.last_class
        if trace.assist != "carry":
            here.append(trace.box)
        if obj.track >= 0:
            ks.keys[(obj.track, j)] = trace.box
            ks.obs.setdefault((obj.track, first), []).append(Observation(trace.box, cur.time, cur.pose))
            ks.boxes.setdefault(j, {})[obj.track] = trace.box
            if p is not None and j - p >= 2:  # K: fill the frames between the two keyframes
                filled = _interpolate(ks, assists, obj.track, p, j, params)
                for h, box in enumerate(filled, start=p + 1):
                    ks.fills[(obj.track, h)] = (box, p, j)
                    ks.boxes.setdefault(h, {})[obj.track] = box
                trace.steps.append(Step("interpolate", "interpolate", trace.box.copy(),
                                        state.clock.tick("interpolate", ("interpolate",)), action="interpolate"))
        gap = j - p if p is not None else 0
        age = len(ks.obs.get((obj.track, first), [])) - 1 if obj.track >= 0 else 0
        records.append(_record(state, scene, cur, obj, trace, gap, age))
    _share_carry_by_group(records, {obj.track: carried[obj.track][1] for obj, _, _ in todo if obj.track in carried})
    return records


def _share_carry_by_group(records: list[dict], source: dict) -> None:
    """``tool_actions`` of a keyframe frame: one carry action per frame the boxes were carried from."""
    for r in records:
        r["tool_actions"] = r["actions"] - r["kinds"].get("carry", 0)
    shares: dict = {}
    for r in records:
        if r["kinds"].get("carry") and r["track"] in source:
            shares.setdefault(source[r["track"]], []).append(r)
    for group in shares.values():
        for r in group:
            r["tool_actions"] += 1.0 / len(group)


def _check_pass(state, ks: _KeyState, scene, assists, j: int, rng_key, target, budget, profile) -> list[dict]:
    """Position j of the check pass: each filled box looked at, edited only while below the target."""
    cur, records = assists[j], []
    for obj in cur.objects:
        if (obj.track, j) not in ks.fills:
            continue
        box, a, b = ks.fills[(obj.track, j)]
        first, last = ks.spans[(obj.track, j)]
        trace = annotate_object(
            state.features, obj.belief, cls=obj.cls, previous_box=box, carry_fn=lambda box=box: box,
            profile=profile, rng=np.random.default_rng([*rng_key, obj.m]), target=target, budget=budget,
            last_class=state.last_class, clock=state.clock, search=(len(cur.objects), 1),
        )
        trace.assist = "interpolate"
        if any(s.op == "class" for s in trace.steps):
            state.last_class = trace.class_name or state.last_class
        seg = (obj.track, first)
        if not any(s.op in ("update", "class") for s in trace.steps):
            ks.untouched[seg] = True
        last_fill = max(h for h in range(first, last + 1) if (obj.track, h) in ks.fills)
        if j == last_fill and ks.untouched.get(seg):  # Shift+K: the fills left as they came are checked
            trace.steps.append(Step("confirm", "confirm", trace.box.copy(), state.clock.tick("confirm", ("confirm",)),
                                    action="confirm"))
        rec = _record(state, scene, cur, obj, trace, b - a, j - first)
        rec["tool_actions"] = rec["actions"] - rec["kinds"].get("carry", 0)  # the Tab select is no tool action
        records.append(rec)
    return records


def _scene_with_keyframes(state, scene, assists, params, si, seed, target, budget, profile, every,
                          min_frames) -> list[dict]:
    """One configuration's annotation of a scene with keyframe interpolation (this module's docstring)."""
    ks = _KeyState(interpolation_method(state.features), every, segments(assists), min_frames)
    records = []
    for j in range(len(assists)):
        records += _keyframe_pass(state, ks, scene, assists, j, params, (seed, 1, si, j), target, budget, profile)
    for j in range(len(assists)):
        records += _check_pass(state, ks, scene, assists, j, (seed, 1, si, j), target, budget, profile)
    n = len(assists)
    state.frame_changes += (len(ks.key_frames) + n - 1) if ks.fills else max(n - 1, 0)
    return records
