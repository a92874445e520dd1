"""The offline driver: the simulated annotator on engine scenes, the engine itself giving the assists.

For every scene, frame by frame (frames with points, in order) and for each configuration, every
scored object (the shared protocol: Car, Van, Truck, Pedestrian, Cyclist with >= min_points
points) is annotated by ``sane.effort.policy.annotate_object``, nearest first. The assists come
from the engine as the platform computes them:

- one-click: ``sane.oneclick.one_click`` at the protocol's simulated click (``sane.metrics``) on a
  context built once per frame (geometric segmenter); with ``image_click`` (opt-in) a click in
  the image of a camera that sees the object comes first (``sane.oneclick.image_click``);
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

Keyframe interpolation (``keyframe_every``; None, the default: off, the frame-by-frame carry
everywhere): ``sane.effort.keyframes``.
"""

from __future__ import annotations

import numpy as np

from sane.autolabel import autolabel_scene
from sane.configurations import CONFIGURATIONS, best_tracker, features_of
from sane.effort.autotracks import ShownTracks
from sane.effort.correct import DEFAULT_BUDGET, DEFAULT_TARGET
from sane.effort.costs import LOOK, Clock
from sane.effort.frames import SHOWN_MIN_POINTS, FrameAssists, _ConfigState, _has_points, _record, _shown
from sane.effort.keyframes import MIN_TRACK_FRAMES, _scene_with_keyframes, interpolation_method
from sane.effort.policy import annotate_object
from sane.effort.profiles import get_profile
from sane.errors import InputError
from sane.iou import bev_iou_matrix
from sane.metrics import evaluable
from sane.tracking import Observation, TrackingParams, track_next_frame

FALSE_TRACK_IOU = 0.1  # a track's box overlapping no reference box this much is on no object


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


def _track_assists(state, k: int, obj, previous):
    """(track_fn, track_offer, key) of the ``auto`` tool for ``obj`` on frame ``k``: the accepted
    track's box already here, else (for an object new on this frame) the undecided track on it."""
    tracks = state.shown
    if tracks is None:
        return None, None, None
    if previous is not None:
        key = tracks.accepted_for(obj.track)
        here = tracks.box(key, k) if key is not None else None
        return ((lambda: (here[0], None)), None, key) if here is not None else (None, None, None)
    key, iou = tracks.offer(k, obj.belief.box)
    if key is None:
        return None, None, None
    box, cls = tracks.box(key, k)
    return None, (box, cls, iou), key


def _annotate_frame(state, scene, prev, cur, params, rng_key, target, budget, profile, k: int = 0) -> list[dict]:
    carried = _carry(state, prev, cur, params) if prev is not None else {}
    if prev is not None:
        state.frame_changes += 1
    gap = int(cur.frame.index - prev.frame.index) if prev is not None else 0
    here = list(carried.values())  # the frame change put every carried box on the frame
    if state.shown is not None:  # and every accepted track has its box here already
        here += [state.shown.box(key, k)[0] for key in state.shown.owner if state.shown.box(key, k) is not None]
    final, age, records = {}, {}, []
    for i, obj in enumerate(cur.objects):
        previous = state.final.get(obj.track) if obj.track >= 0 else None
        track_fn, track_offer, key = _track_assists(state, k, obj, previous)
        props, prop_cls = _shown(cur, here) if "proposals" in state.features else (None, None)
        trace = annotate_object(
            state.features, obj.belief, cls=obj.cls, previous_box=previous, proposals=props,
            proposal_classes=prop_cls, click=obj.click,
            oneclick_fn=(lambda _c, o=obj: cur.one_click(o)) if "oneclick" in state.features else None,
            image_click_fn=cur.image_fn(obj) if "oneclick" in state.features else None,
            carry_fn=(lambda t=obj.track: carried.get(t)) if previous is not None else None,
            profile=profile, rng=np.random.default_rng([*rng_key, obj.m]), target=target, budget=budget,
            last_class=state.last_class, clock=state.clock, search=(len(cur.objects), len(cur.objects) - i),
            track_fn=track_fn, track_offer=track_offer,
        )
        if trace.assist not in ("carry", "track") or any(s.op in ("class", "accept_track") for s in trace.steps):
            state.last_class = trace.class_name or state.last_class  # creating or classing sets it
        n_before = state.age.get(obj.track, 0) if previous is not None else 0
        records.append(_record(state, scene, cur, obj, trace, gap if previous is not None else 0, n_before))
        if trace.assist == "track":
            if track_offer is not None:
                state.shown.accept(key, obj.track)
                here.append(trace.box)
            state.shown.edited(key, k, trace.box)  # an edit makes this a keyframe: the later frames re-fit
        elif trace.assist != "carry":
            here.append(trace.box)
        if obj.track >= 0:
            final[obj.track] = trace.box
            age[obj.track] = n_before + 1
    _share_the_carry_key(records)
    if state.shown is not None:
        _reject_false_tracks(state, cur, k, records, profile)
    state.history = {t: h for t, h in state.history.items() if t in final}
    state.final, state.age = final, age
    return records


def _reject_false_tracks(state, cur, k: int, records: list[dict], profile) -> None:
    """The undecided tracks on frame ``k`` on no object at all (false detections): the person looks
    at each and rejects it (a click on it, the reject key: the cost of an accept), on all its frames
    at once. The cost is shared by the frame's objects (kept for the next frame's when it has none)."""
    tracks = state.shown
    labels = np.asarray(cur.frame.labels.boxes, dtype=np.float64).reshape(-1, 7)
    seconds = actions = 0.0
    for key in tracks.undecided_on(k):
        box = tracks.box(key, k)[0]
        if not evaluable(cur.frame, box[None], np.array([SHOWN_MIN_POINTS]), 0)[0]:
            continue  # where the reference labels nothing (outside KITTI's camera view): not judged
        if len(labels) and bev_iou_matrix(box[None], labels)[0].max() >= FALSE_TRACK_IOU:
            continue  # on an object the protocol does not score here: left for when it does
        tracks.reject(key)
        seconds += LOOK * get_profile(profile).time_factor + state.clock.tick("accept", ("reject",))
        actions += 1.0
    state.owed_seconds += seconds
    state.owed_actions += actions
    if records and state.owed_actions:
        share_s, share_a = state.owed_seconds / len(records), state.owed_actions / len(records)
        for r in records:
            r["seconds"] += share_s
            r["actions"] += share_a
            r["tool_actions"] += share_a
        state.owed_seconds = state.owed_actions = 0.0


def _share_the_carry_key(records: list[dict]) -> None:
    """``tool_actions``: the actions as the tool records them (``tasks.effort``, Table 2). The frame
    change's carry key is one action for every box it carried, so each carried object counts its
    share of it; selecting the carried box (the policy's per-object carry step, 0.28 s of Tab) is
    not an action the tool records. ``actions`` stays the policy's own count."""
    carried = [r for r in records if r["kinds"].get("carry")]
    for r in records:
        n = r["kinds"].get("carry", 0)
        r["tool_actions"] = r["actions"] - n + (1.0 / len(carried) if n else 0.0)


def scene_track_proposals(scene):
    """The scene's whole-track pre-labels (``sane.autolabel``) over its frames with points, as the
    platform's precompute makes them for the ``auto`` tool."""
    frames = [f for f in scene.frames if _has_points(f)]
    times = [f.timestamp for f in frames]
    labels = autolabel_scene([f.points for f in frames], [f.pose for f in frames],
                             times if all(t is not None for t in times) else None)
    for f in frames:
        f.drop_points()
    return labels


def effort_records(scenes, configurations=None, *, profile="skilled", seed: int = 0,
                   target: float = DEFAULT_TARGET, min_points: int = 20, budget: int = DEFAULT_BUDGET,
                   params: TrackingParams | None = None,
                   keyframe_every: int | None = None,
                   min_track_frames: int = MIN_TRACK_FRAMES,
                   image_click: bool = False) -> tuple[list[dict], dict]:
    """Per-object records of every configuration over ``scenes``, and per-configuration frame changes.

    keyframe_every: k of the keyframe interpolation where the configuration offers it
    (``sane.effort.keyframes``); None: no interpolation anywhere (the frame-by-frame carry, as before
    it existed).
    min_track_frames: segments shorter than this are carried frame by frame even so.
    image_click: where a configuration would one-click an object a camera of the frame sees, the
    annotator clicks in the image instead (``FrameAssists.image_fn``); off: no image is looked at.
    """
    names = list(configurations or CONFIGURATIONS)
    feats = {n: features_of(n) for n in names}
    if keyframe_every is not None and int(keyframe_every) < 1:
        raise InputError(f"keyframe_every must be >= 1, got {keyframe_every}")
    keyed = {n for n in names if keyframe_every is not None and interpolation_method(feats[n]) is not None}
    prof = get_profile(profile)
    params = params or TrackingParams()
    want_proposals = any("proposals" in f for f in feats.values())
    records: list[dict] = []
    frame_changes = dict.fromkeys(names, 0)
    for si, scene in enumerate(scenes):
        states = [_ConfigState(n, feats[n], Clock(prof)) for n in names]
        assists: list[FrameAssists] = []
        if keyed:  # keyframes need the whole scene's tracks first
            for k, frame in enumerate(f for f in scene.frames if _has_points(f)):
                assists.append(FrameAssists(frame, (seed, 0, si, k), prof, min_points, want_proposals,
                                            image_click))
                assists[-1].release()
        else:
            assists = (FrameAssists(frame, (seed, 0, si, k), prof, min_points, want_proposals, image_click)
                       for k, frame in enumerate(f for f in scene.frames if _has_points(f)))
        if any("tracks" in s.features for s in states):
            labels = scene_track_proposals(scene)
            for state in states:
                state.shown = ShownTracks(labels) if "tracks" in state.features else None
        prev, seen = None, []
        for k, cur in enumerate(assists):
            for state in states:
                if state.name not in keyed:
                    records += _annotate_frame(state, scene, prev, cur, params, (seed, 1, si, k), target, budget, prof,
                                               k)
            if prev is not None:
                prev.release()
            prev = cur
            seen.append(cur)
        if prev is not None:
            prev.release()
        for state in states:
            if state.name in keyed:
                records += _scene_with_keyframes(state, scene, seen, params, si, seed, target, budget, prof,
                                                 int(keyframe_every), int(min_track_frames))
                for a in seen:
                    a.release()
            frame_changes[state.name] += state.frame_changes
    return records, frame_changes
