"""What the simulated annotator does, one action at a time, and what became of one object.

A ``Step`` is one action of the tool with the box as it is after it, so a driver can replay it
(send the same request and event the browser would) and a report can time it. ``op`` tells the
driver what to send:

- ``create``: create a box ``box`` (drawn by hand: source "manual");
- ``update``: set the current box to ``box`` (a key nudge or a drag);
- ``oneclick``: one-click at ``click`` (the driver asked its one-click for the box already; it
  creates it with source "one_click"); ``box`` is None when the click found no object;
- ``accept``: accept the proposal ``proposal_index`` (its box is ``box``);
- ``carry``: keep the box the tracker carried to this frame (nothing to send but a select);
- ``accept_track``: accept the whole-track pre-label on the object (the ``auto`` tool): its boxes on
  all its frames, ``box`` the one on this frame;
- ``select``: select a box already on the frame (an accepted track's) before editing it (Tab);
- ``class``: set the current box's class to ``class_name``;
- ``interpolate``: K on the keyframe box ``box``: the tool fills the frames between it and the
  track's previous keyframe (offline driver only, ``sane.effort.run``);
- ``confirm``: Shift+K: the track's interpolated boxes left as they were lose their mark.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OPS = ("create", "update", "oneclick", "accept", "accept_track", "select", "carry", "class", "interpolate", "confirm")


@dataclass
class Step:
    kind: str  # a cost kind of sane.effort.costs (click, drag, key, accept, carry, class, frame, ...)
    op: str  # what the driver must do (OPS)
    box: np.ndarray | None  # (7,) the box after the step; None when the step produced none
    seconds: float  # modelled time of the step (sane.effort.costs.Clock)
    action: str = ""  # the tool's name for it: "draw", "move", "rotate", "resize", "drag x+y-", ...
    click: np.ndarray | None = None  # (3,) for op "oneclick"
    proposal_index: int | None = None  # for op "accept"
    class_name: str | None = None  # for op "class"

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "kind": self.kind, "op": self.op, "action": self.action, "seconds": float(self.seconds),
            "box": None if self.box is None else [float(v) for v in self.box],
            "click": None if self.click is None else [float(v) for v in self.click],
            "proposal_index": self.proposal_index, "class_name": self.class_name,
        }


@dataclass
class ObjectTrace:
    """One object annotated end to end: the steps, the final box, which assist gave the start."""

    steps: list[Step]
    box: np.ndarray | None
    assist: str  # carry | track | proposal | oneclick | draw (| interpolate, set by sane.effort.run): the start
    reached: bool  # BEV IoU with the seen box reached the target
    class_name: str | None = None  # the class the box ends with
    iou_seen: float = 0.0  # BEV IoU of the final box with what the annotator saw
    failed: list[str] = field(default_factory=list)  # assists tried first that gave no box
    looking: float = 0.0  # seconds spent finding the object and checking its box (no action)

    @property
    def actions(self) -> int:
        return len(self.steps)

    @property
    def seconds(self) -> float:
        """The hands' time (the steps) and the eyes' (``looking``)."""
        return float(sum(s.seconds for s in self.steps)) + float(self.looking)
