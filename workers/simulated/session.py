"""One simulated worker's session on one assignment: the tool's HTTP calls, the policy, the replay.

What the session sends, in order (``workers.simulated`` has the whole mapping):

1. ``GET <api>`` (the assignment: frames, ontology, features, trackers, settings; opening it starts
   it), ``PATCH settings/`` only when the tool's tracker is not the configuration's strongest
   (``sane.configurations.best_tracker``: the worker picks it in the settings panel), ``GET
   boxes/?deleted=1``.
2. Per frame, in order: on a frame change (the → key) the live boxes of the previous frame go to
   ``POST frames/<prev>/track/`` with the tracker, the carried boxes are created (source "tracked")
   with one ``carry`` action; then ``GET`` the points payload, a ``frame_view`` event, ``GET
   frames/<i>/proposals/`` where the configuration has proposals.
3. Per scored object, nearest first: ``sane.effort.policy.annotate_object`` decides; its one-click
   is ``POST frames/<i>/oneclick/`` at the click, its carry is the box the frame change carried, its
   proposals are those the tool shows (``Tool.visible_proposals``). Each returned Step is replayed:
   one write through ``sync/`` per step that changes a box and the ``action`` event the browser
   records for it; a step that changes nothing (a carry's Tab, a failed one-click, an edit equal to
   the box) sends nothing, as the browser sends nothing.
4. Carried boxes whose object is not scored on this frame are deleted (one Delete key each), as the
   offline driver drops them.
5. A ``hidden`` event at the session's end, then ``POST submit/``.

The simulated clock advances by each Step's modelled seconds (``sane.effort.costs``), by one
``frame`` key per frame change and one ``key`` per delete; the policy's own KLM ``Clock`` (one per
session) sees only the objects' steps, as in ``sane.effort.run``.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from sane.configurations import best_tracker
from sane.effort.autotracks import ShownTracks, tracks_from_answer
from sane.effort.costs import LOOK, Clock, seconds
from sane.effort.policy import DEFAULT_BUDGET, DEFAULT_TARGET, annotate_object
from sane.effort.profiles import get_profile
from sane.effort.run import FALSE_TRACK_IOU
from sane.iou import bev_iou_matrix
from sane.payload import decode_payload
from workers.simulated.browser import NotStarted, Started, ToolApi
from workers.simulated.eyes import MIN_POINTS, Eyes, SeenObject
from workers.simulated.tool import SimClock, Tool


@dataclass
class SessionResult:
    assignment: int
    configuration: str
    records: list[dict] = field(default_factory=list)  # one per object annotated
    actions: Counter = field(default_factory=Counter)  # action events sent, by data.what
    frame_changes: int = 0
    deleted: int = 0  # carried boxes deleted (their object is not scored there)
    seconds: float = 0.0  # the simulated clock over the session (steps, frame changes, deletes)
    wall_seconds: float = 0.0  # how long the session really took (the program's own speed)
    answer: dict = field(default_factory=dict)  # what submit/ answered

    @property
    def objects(self) -> int:
        return len(self.records)

    @property
    def policy_seconds(self) -> float:
        return float(sum(r["seconds"] for r in self.records))


class _Frame:
    """One frame of the session: its index, what the frame change carried here, its proposals."""

    def __init__(self, info: dict, carried: dict, proposals: list):
        self.index = int(info["index"])
        self.frame_id = info["frame_id"]
        self.carried = carried  # platform track id -> uid of the box carried here
        self.proposals = proposals
        self.used: set = set()


class Session:
    def __init__(self, client, started: Started, *, seed: int, profile, clock: SimClock,
                 target: float = DEFAULT_TARGET, budget: int = DEFAULT_BUDGET, min_points: int = MIN_POINTS):
        self.api = ToolApi(client, started)
        self.started = started
        self.profile = get_profile(profile)
        self.seed, self.target, self.budget, self.min_points = int(seed), float(target), int(budget), int(min_points)
        self.clock = clock

    # --- set-up -------------------------------------------------------------------------------

    def open(self) -> dict:
        info = self.api.get("")
        if not info.get("writable"):
            raise NotStarted(f"assignment {info.get('id')} is {info.get('status')}: nothing to do")
        best = best_tracker(info["features"])
        if self.method(info) != best:
            info["settings"] = self.api.patch("settings/", {"tracker": best})
        if self.api.get("boxes/?deleted=1"):
            raise NotStarted(f"assignment {info['id']} has boxes already: a simulated worker does not resume work")
        return info

    @staticmethod
    def method(info: dict) -> str:
        """frames.js ``carry``: the tracker setting when the configuration allows it, else copy."""
        tracker = (info.get("settings") or {}).get("tracker")
        return tracker if tracker in (info.get("trackers") or []) else "copy"

    # --- the session --------------------------------------------------------------------------

    def run(self) -> SessionResult:
        wall = time.monotonic()
        info = self.open()
        self.info, self.features = info, list(info["features"])
        self.tool = Tool(self.api, info, self.clock)
        self.eyes = Eyes(self.started.assignment, self.seed, self.profile, self.min_points)
        self.policy_clock = Clock(self.profile)
        self.load_tracks()
        result = SessionResult(info["id"], info.get("configuration", ""))
        start = self.clock.t
        final: dict[int, tuple[int, str]] = {}  # reference track -> (platform track id, uid) on the previous frame
        prev = None
        for f in info["frames"]:
            carried = {}
            if prev is not None:
                self.clock.advance(seconds("frame", self.profile))
                carried = self.carry(prev, int(f["index"]))
                result.frame_changes += 1
            frame = self.show(f, carried)
            final = self.annotate_frame(frame, final, result)
            result.deleted += self.drop_unscored(frame)
            self.tool.flush()
            prev = frame.index
        self.tool.event("hidden", prev)  # the session ends here (see workers.simulated: the clock)
        self.tool.flush()
        result.answer = self.api.post("submit/")
        result.actions = Counter(self.tool.actions)
        result.seconds = self.clock.t - start
        result.wall_seconds = time.monotonic() - wall
        return result

    def carry(self, src: int, dst: int) -> dict:
        """frames.js ``next``: carry the previous frame's boxes here with the tracker (one action)."""
        tool = self.tool
        here, there = tool.live(src), tool.live(dst)
        have = {b.track_id for b in there}
        boxes = [b for b in here if b.track_id not in have]
        if not boxes:
            return {}
        tool.flush()  # the tracker reads the track's earlier boxes from the server
        method = self.method(self.info)
        res = self.api.post(f"frames/{src}/track/", {
            "method": method, "boxes": [{"track_id": b.track_id, "box": [float(v) for v in b.box]} for b in boxes],
            "obstacles": [[float(v) for v in b.box] for b in there]})
        by_track = {b.track_id: b for b in boxes}
        carried = {}
        for tb in res["boxes"]:
            source = by_track[int(tb["track_id"])]
            carried[int(tb["track_id"])] = tool.create(int(res["to_frame"]), int(tb["track_id"]), source.class_name,
                                                       "tracked", tb["box"])
        if carried:
            uids = list(carried.values())
            tool.action("carry", src, uids[0] if len(uids) == 1 else None, method=method, boxes=len(uids))
        return carried

    def show(self, f: dict, carried: dict) -> _Frame:
        """frames.js ``show``: the points, the frame_view event, the proposals (proposals.js ``load``)."""
        payload = self.api.points(f["points_url"])
        self.points = decode_payload(payload)
        self.tool.event("frame_view", int(f["index"]), data={"points": int(self.points.shape[0]),
                                                             "bytes": len(payload)})
        proposals = self.api.get(f"frames/{f['index']}/proposals/") if "proposals" in self.features else []
        return _Frame(f, carried, proposals)

    # --- the auto tool's whole tracks (static/annotate/track_proposals.js) ----------------------

    def load_tracks(self) -> None:
        """The task's track proposals, as the tool loads them once (``GET track-proposals/``)."""
        self.tracks = None
        self.track_uids: dict[int, dict[int, str]] = {}  # accepted track key -> frame -> uid
        if "tracks" in self.features:
            self.tracks = ShownTracks(tracks_from_answer(self.api.get("track-proposals/")), min_confidence=0.0)

    def track_assists(self, index: int, obj: SeenObject, before):
        """(track_fn, track_offer, key) as ``sane.effort.run`` gives them: the accepted track's box
        already on this frame, else for an object new here the undecided track on it."""
        if self.tracks is None:
            return None, None, None
        if before is not None:
            key = self.tracks.accepted_for(before[0])  # the platform track id the accepted track got
            if key is None or index not in self.track_uids[key]:
                return None, None, None
            b = self.tool.boxes[self.track_uids[key][index]]
            return (lambda: (b.box.copy(), b.class_name)), None, key
        key, iou = self.tracks.offer(index, obj.belief.box)
        if key is None:
            return None, None, None
        box, cls = self.tracks.box(key, index)
        return None, (box, cls, iou), key

    def accept_track(self, key: int, index: int) -> str:
        """track_proposals.js ``accept``: the track's boxes on all its frames, one track id, one action."""
        tool, tr = self.tool, self.tracks.tracks[key]
        cls = tr.class_name if tr.class_name in tool.ontology else tool.last_class
        track_id = tool.next_track_id()
        uids = {int(k): tool.create(int(k), track_id, cls, "track", box) for k, box in zip(tr.frames, tr.boxes)}
        self.track_uids[key] = uids
        self.tracks.accept(key, track_id)
        tool.last_class = cls
        tool.event("track_accept", index, data={"track_key": int(key), "track_id": track_id, "frames": sorted(uids)})
        tool.action("accept_track", index, uids[index], track=int(key), boxes=len(uids))
        return uids[index]

    def refit_track(self, key: int, index: int) -> None:
        """An edit of an accepted track's box on frame ``index`` re-fits its later frames (one write each,
        part of the edit's action: ``sane.effort.autotracks.refit_after_edit``)."""
        uids = self.track_uids[key]
        frames = sorted(uids)
        boxes = np.array([self.tool.boxes[uids[k]].box for k in frames])
        j = frames.index(index)
        self.tracks.boxes[key] = boxes.copy()
        self.tracks.edited(key, index, self.tool.boxes[uids[index]].box)
        refit = self.tracks.boxes[key]
        for k, box in zip(frames[j + 1:], refit[j + 1:]):
            self.tool.update(uids[k], box=box)

    def reject_false_tracks(self, index: int) -> None:
        """Undecided tracks on this frame on no reference box at all: rejected, one action each (as
        ``sane.effort.run``; the session judges every box the references cover)."""
        refs = self.eyes.reference_boxes(index)
        for key in self.tracks.undecided_on(index):
            box = self.tracks.box(key, index)[0]
            if len(refs) and bev_iou_matrix(box[None], refs)[0].max() >= FALSE_TRACK_IOU:
                continue
            self.tracks.reject(key)
            self.clock.advance(LOOK * self.profile.time_factor + self.policy_clock.tick("accept", ("reject",)))
            self.tool.event("track_reject", index, data={"track_key": int(key)})
            self.tool.action("reject_track", index, None, track=int(key))

    def annotate_frame(self, frame: _Frame, final: dict, result: SessionResult) -> dict:
        now: dict[int, tuple[int, str]] = {}
        objects = self.eyes.objects(frame.index, self.points)
        for i, obj in enumerate(objects):
            before = final.get(obj.track) if obj.track >= 0 else None
            record, track_uid = self.annotate(frame, obj, before, search=(len(objects), len(objects) - i))
            result.records.append(record)
            if obj.track >= 0 and track_uid is not None:
                now[obj.track] = track_uid
            self.tool.flush()
        if self.tracks is not None:
            self.reject_false_tracks(frame.index)
            self.tool.flush()
        return now

    def annotate(self, frame: _Frame, obj: SeenObject, before, search: tuple[int, int] | None = None):
        """One object: the policy with the API's assists, then its steps replayed; (record, (track, uid)).
        ``search``: (the frame's objects, those without a box yet), as the offline driver passes."""
        tool, index = self.tool, frame.index
        previous_box = tool.boxes[before[1]].box.copy() if before is not None else None
        carried_uid = frame.carried.get(before[0]) if before is not None else None
        shown = tool.visible_proposals(index, frame.proposals) if "proposals" in self.features else None
        answers: list[dict] = []

        def oneclick_fn(point):
            if tool.boxed_at(index, point) is not None:
                return None  # the click selects the box there: no one-click request
            res = self.api.post(f"frames/{index}/oneclick/", {"click": [float(v) for v in point]})
            answers.append(res)
            return {"ok": bool(res.get("ok")), "box": res.get("box"), "class_name": res.get("class_name")}

        def carry_fn():
            if carried_uid is None:
                return None
            b = tool.boxes[carried_uid]
            return b.box.copy(), b.class_name

        track_fn, track_offer, key = self.track_assists(index, obj, before)
        last_class = tool.last_class
        trace = annotate_object(
            self.features, obj.belief, cls=obj.cls, previous_box=previous_box,
            proposals=None if shown is None else np.array([p["box"] for p in shown], dtype=np.float64).reshape(-1, 7),
            proposal_classes=None if shown is None else [p["class_name"] for p in shown], click=obj.click,
            oneclick_fn=oneclick_fn if "oneclick" in self.features else None,
            carry_fn=carry_fn if previous_box is not None else None, profile=self.profile,
            rng=self.eyes.rng(index, obj.m), target=self.target, budget=self.budget, last_class=last_class,
            clock=self.policy_clock, search=search, track_fn=track_fn, track_offer=track_offer)
        self.clock.advance(trace.looking)  # finding the object and looking its box over: no request
        sent_before = sum(tool.actions.values())
        present = self.track_uids[key].get(index) if track_fn is not None else None
        uid = self.replay(frame, trace, carried_uid if present is None else present, shown, answers, key)
        if trace.assist == "track" and key in self.track_uids:
            self.refit_track(key, index)
        if uid is not None:
            frame.used.add(uid)
        kinds = Counter(s.kind for s in trace.steps)
        record = {"frame": frame.frame_id, "index": index, "track": obj.track, "m": obj.m, "class": obj.cls,
                  "assist": trace.assist, "failed": list(trace.failed), "actions": trace.actions,
                  "sent": sum(tool.actions.values()) - sent_before, "seconds": trace.seconds, "kinds": dict(kinds),
                  "reached": trace.reached, "iou_seen": trace.iou_seen, "last_class": last_class,
                  "class_name": trace.class_name}
        track_uid = (tool.boxes[uid].track_id, uid) if uid is not None else None
        return record, track_uid

    def replay(self, frame: _Frame, trace, carried_uid, shown, answers, track_key=None) -> str | None:
        """Send what the browser sends for each Step; returns the object's box uid. ``carried_uid``: the
        box already on the frame for it (carried, or an accepted track's)."""
        tool, index = self.tool, frame.index
        uid = carried_uid if trace.assist == "track" else None  # an accepted track's box: there already
        for step in trace.steps:
            self.clock.advance(step.seconds)
            box = step.box
            if step.op in ("carry", "select"):
                uid = carried_uid  # Tab selects the carried box: nothing is sent
            elif step.op == "accept_track":
                uid = self.accept_track(track_key, index)
            elif step.op == "create":
                uid = tool.create(index, tool.next_track_id(), tool.last_class, "manual", box)
                tool.action("draw", index, uid)
            elif step.op == "oneclick":
                if step.box is None:  # the click found no object: no box, the click was made (tools.js)
                    tool.action("click", index, None, found=False)
                    continue
                cls = answers[-1].get("class_name")
                cls = cls if cls in tool.ontology else tool.last_class
                uid = tool.create(index, tool.next_track_id(), cls, "one_click", box)
                tool.last_class = cls
                tool.action("click", index, uid)
            elif step.op == "accept":
                p = shown[step.proposal_index]
                cls = p["class_name"] if p["class_name"] in tool.ontology else tool.last_class
                uid = tool.create(index, tool.next_track_id(), cls, "proposal", box)
                tool.last_class = cls
                tool.action("accept", index, uid, proposal=p["id"])
            elif step.op == "class":
                tool.last_class = step.class_name
                if tool.update(uid, class_name=step.class_name):
                    tool.action("class", index, uid, class_name=step.class_name)
            elif step.op == "update":
                if tool.update(uid, box=box):
                    if step.kind == "drag":
                        tool.action("drag", index, uid, mode=step.action.removeprefix("drag "), view="bev")
                    else:
                        tool.action("key", index, uid, op=step.action)
        return uid

    def drop_unscored(self, frame: _Frame) -> int:
        """Boxes the frame change carried here for objects not scored here: Tab to them, Delete."""
        n = 0
        for uid in frame.carried.values():
            if uid in frame.used or self.tool.boxes[uid].deleted:
                continue
            self.clock.advance(seconds("key", self.profile))
            if self.tool.update(uid, deleted=True):
                self.tool.action("key", frame.index, uid, op="delete")
                n += 1
        return n
