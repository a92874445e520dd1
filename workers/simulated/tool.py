"""The annotation tool's state in a simulated worker's browser, as ``static/annotate/`` keeps it.

- boxes with their versions (``store.js``): a create is version 1, every accepted update bumps it; an
  update names the version it is based on (``base``);
- the sync queue (``sync.js``): box writes ``{id, op, uid, base, state, client_time}`` and events
  ``{uid, kind, frame, box, data, client_time}``, sent in order as ``POST sync/`` batches (at most 100
  writes and 300 events each). Unlike the browser, an unsent update is never merged into the one
  before it: in the simulation every key press or drag is one save;
- ``action(what, ...)`` (``app.js``): the ``action`` event of each user action that creates or changes
  a box; ``last_class`` (``app.js`` ``lastClass``): "Car" when the ontology has it, then the class of
  each created box and each class key;
- the tool's geometry tests (``static/common/geometry.js``) and its rule for which proposals it shows
  (``proposals.js``).

Every write and event carries ``client_time`` from the simulated clock (``SimClock``).
"""

from __future__ import annotations

import math
import uuid
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np

from workers.simulated.client import SimulationError

MAX_OPS, MAX_EVENTS = 100, 300  # sync.js
PROPOSAL_MIN_POINTS = 40  # proposals.js
PROPOSAL_MAX_SHOWN = 30  # proposals.js
ONECLICK_BOXED_MARGIN = 0.05  # tools.js: a click inside a box (with this margin) selects it instead


def contains(box, x, y, z, margin: float = 0.0) -> bool:
    """geometry.js ``contains``: the point lies in the box grown by ``margin``."""
    c, s = math.cos(box[6]), math.sin(box[6])
    dx, dy = x - box[0], y - box[1]
    lx, ly, lz = c * dx + s * dy, -s * dx + c * dy, z - box[2]
    return abs(lx) <= box[3] / 2 + margin and abs(ly) <= box[4] / 2 + margin and abs(lz) <= box[5] / 2 + margin


def _corners(box) -> list[tuple[float, float]]:
    c, s, hl, hw = math.cos(box[6]), math.sin(box[6]), box[3] / 2, box[4] / 2
    return [(box[0] + c * u - s * v, box[1] + s * u + c * v) for u, v in ((hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw))]


def footprints_overlap(a, b) -> bool:
    """geometry.js ``footprintsOverlap``: separating axes, overlaps thinner than 5 cm do not count."""
    pa, pb = _corners(a), _corners(b)
    for yaw in (a[6], a[6] + math.pi / 2, b[6], b[6] + math.pi / 2):
        ax, ay = math.cos(yaw), math.sin(yaw)
        ra, rb = [x * ax + y * ay for x, y in pa], [x * ax + y * ay for x, y in pb]
        if max(ra) <= min(rb) + 0.05 or max(rb) <= min(ra) + 0.05:
            return False
    return True


class SimClock:
    """The worker's clock: seconds since ``start`` (a time in the past, see ``workers.simulated``)."""

    def __init__(self, start: datetime):
        self.start = start
        self.t = 0.0

    def advance(self, seconds: float) -> None:
        self.t += float(seconds)

    def now(self) -> datetime:
        return self.start + timedelta(seconds=self.t)

    def iso(self) -> str:
        return self.now().isoformat()


@dataclass
class BoxState:
    uid: str
    frame: int
    track_id: int
    class_name: str
    source: str
    box: np.ndarray
    version: int = 1
    deleted: bool = False
    locked: bool = False


def _floats(box) -> list[float]:
    return [float(v) for v in np.asarray(box, dtype=np.float64).reshape(7)]


class Tool:
    """One assignment's boxes, sync queue and action events (``info``: GET /api/assignments/<id>/)."""

    def __init__(self, api, info: dict, clock: SimClock):
        self.api = api
        self.info = info
        self.clock = clock
        self.ontology = list(info.get("ontology") or [])
        self.last_class = "Car" if "Car" in self.ontology else (self.ontology[0] if self.ontology else "Car")
        self.boxes: dict[str, BoxState] = {}
        self.ops: list[dict] = []
        self.events: list[dict] = []
        self.actions: Counter = Counter()  # action events sent, by data.what
        self.requests = 0  # sync requests sent

    # --- the store ----------------------------------------------------------------------------

    def live(self, frame: int) -> list[BoxState]:
        return [b for b in self.boxes.values() if b.frame == frame and not b.deleted]

    def next_track_id(self) -> int:
        """store.js ``nextTrackId``: one more than any track id the assignment has (deleted boxes too)."""
        return max((b.track_id for b in self.boxes.values()), default=-1) + 1

    def create(self, frame: int, track_id: int, class_name: str, source: str, box) -> str:
        uid = str(uuid.uuid4())
        state = {"frame": frame, "track_id": int(track_id), "class_name": class_name, "source": source,
                 "locked": False, "deleted": False, "box": _floats(box)}
        self.ops.append({"id": str(uuid.uuid4()), "op": "create", "uid": uid, "base": None, "state": state,
                         "client_time": self.clock.iso()})
        self.boxes[uid] = BoxState(uid, frame, int(track_id), class_name, source,
                                   np.asarray(box, dtype=np.float64).reshape(7).copy())
        return uid

    def update(self, uid: str, *, box=None, class_name: str | None = None, deleted: bool | None = None) -> bool:
        """One write of the changes; False (nothing queued) when they change nothing (app.js ``edit``)."""
        cur = self.boxes[uid]
        state: dict = {}
        if box is not None and not np.array_equal(np.asarray(box, dtype=np.float64).reshape(7), cur.box):
            state["box"] = _floats(box)
        if class_name is not None and class_name != cur.class_name:
            state["class_name"] = class_name
        if deleted is not None and bool(deleted) != cur.deleted:
            state["deleted"] = bool(deleted)
        if not state:
            return False
        self.ops.append({"id": str(uuid.uuid4()), "op": "update", "uid": uid, "base": cur.version, "state": state,
                         "client_time": self.clock.iso()})
        cur.version += 1
        if "box" in state:
            cur.box = np.asarray(box, dtype=np.float64).reshape(7).copy()
        cur.class_name = state.get("class_name", cur.class_name)
        cur.deleted = state.get("deleted", cur.deleted)
        return True

    # --- events -------------------------------------------------------------------------------

    def event(self, kind: str, frame: int | None, box: str | None = None, data: dict | None = None) -> None:
        self.events.append({"uid": str(uuid.uuid4()), "kind": kind, "frame": frame, "box": box, "data": data or {},
                            "client_time": self.clock.iso()})

    def action(self, what: str, frame: int, box: str | None, **data) -> None:
        """app.js ``action``: one user action that created or changed a box."""
        self.event("action", frame, box, {"what": what, **data})
        self.actions[what] += 1

    # --- saving -------------------------------------------------------------------------------

    def flush(self) -> None:
        """Send everything queued (sync.js ``run``); every write must be stored."""
        while self.ops or self.events:
            ops, events = self.ops[:MAX_OPS], self.events[:MAX_EVENTS]
            res = self.api.post("sync/", {"ops": ops, "events": events})
            self.requests += 1
            self.ops, self.events = self.ops[len(ops):], self.events[len(events):]
            for r in res.get("results", []):
                if r.get("status") not in (200, 201):
                    raise SimulationError(f"the server refused a box write ({r.get('status')}): {r.get('detail')}")
                b = self.boxes.get(str(r.get("uid")))
                if b is not None and r.get("box") and not any(o["uid"] == b.uid for o in self.ops):
                    b.version = int(r["box"]["version"])

    # --- what the tool shows ------------------------------------------------------------------

    def visible_proposals(self, frame: int, proposals: list[dict]) -> list[dict]:
        """proposals.js ``visible``: likely ones with enough points, under no box, nearest first, 30 at most."""
        settings = self.info.get("settings") or {}
        if "proposals" not in (self.info.get("features") or []) or not settings.get("show_proposals", True):
            return []
        min_score = 0.0 if settings.get("show_unlikely_proposals") else float(self.info.get("proposal_min_score") or 0)
        boxes = [b.box for b in self.live(frame)]
        shown = [p for p in proposals if p["score"] >= min_score and p["point_count"] >= PROPOSAL_MIN_POINTS
                 and not any(footprints_overlap(b, p["box"]) for b in boxes)]
        shown.sort(key=lambda p: math.hypot(p["box"][0], p["box"][1]))
        return shown[:PROPOSAL_MAX_SHOWN]

    def boxed_at(self, frame: int, point) -> BoxState | None:
        """tools.js ``oneClickAt``: a click inside a box selects it (no one-click request is made)."""
        x, y, z = (float(v) for v in point)
        return next((b for b in self.live(frame) if contains(b.box, x, y, z, ONECLICK_BOXED_MARGIN)), None)
