"""The written time model: seconds per action of the annotation tool, from the keystroke-level model.

Why the keystroke-level model (KLM): it predicts the time a practised user needs for a known
sequence of keys and mouse actions from a handful of measured operators, which is what the
simulated annotator produces. Operators (Card, Moran & Newell 1980, "The keystroke-level model for
user performance time with interactive systems", CACM 23(7), Table 2; the same values in their
1983 book "The Psychology of Human-Computer Interaction"):

- K = 0.28 s a keystroke (their "average non-secretary typist", 40 wpm);
- P = 1.10 s pointing the mouse at a target on the display (Fitts' law average, 0.8-1.5 s);
- B = 0.10 s pressing or releasing a mouse button (a click, BB, is 0.20 s);
- H = 0.40 s homing the hand between keyboard and mouse;
- M = 1.35 s mental preparation.

Each action kind is a sum of operators (``BASE_SECONDS``); ``Clock`` adds M and H by the KLM's
placement heuristics: M before each new unit of work (a new object, a different operation) but not
inside a run of the same key (KLM rule 1: a run of presses is one cognitive unit), one M for each
parameter an action decides by hand (a drawn rectangle decides the position, the length and the
width at once: three), and H whenever the hand moves between mouse and keyboard.

Looking is timed too, not only the hands (``search_seconds``, ``check_seconds``):

- **Finding the next object.** Where the tool does not show it (no carried box, no proposal on
  it), the person searches the frame: a serial self-terminating search (Treisman & Gelade 1980, "A
  feature-integration theory of attention", Cognitive Psychology 12(1)) over the frame's objects,
  of which ``targets`` still want a box: (items + 1) / (targets + 1) candidates inspected on average,
  each one fixation of ``SEARCH_FIXATION``. A shown box is found with one fixation.
- **Checking a box.** A box the person did not shape by hand (a carry, a proposal, a one-click) is
  looked at in each view it needs (the bird's-eye view for position, heading, length and width, the
  side and front views for the height: ``CHECK_VIEWS``), each look a fixation of scene perception
  and one cognitive cycle for the verdict; a box right as it came costs no edit. A drawn box was
  looked at while drawing; its height is the tool's, so the side view is checked.

The fixation times are Rayner's (1998, "Eye movements in reading and information processing: 20
years of research", Psychological Bulletin 124(3), Table 1: mean fixation 275 ms in visual search,
330 ms in scene perception); the cognitive cycle the Model Human Processor's (Card, Moran & Newell
1983, 70 ms). The tool shows all four views at once (static/annotate/viewer.js), so checking needs
no view change. A profile's ``time_factor`` scales everything (crowd
workers are slower than the practised user the KLM describes; see ``sane.effort.profiles``).
"""

from __future__ import annotations

from sane.errors import InputError

# KLM operators (Card, Moran & Newell 1980, Table 2), seconds.
K = 0.28  # keystroke, average non-secretary typist
P = 1.10  # point with the mouse at a target on the display
B = 0.10  # press or release a mouse button
H = 0.40  # home the hand between keyboard and mouse
M = 1.35  # mental preparation

# Looking (Rayner 1998, Table 1; Card, Moran & Newell 1983), seconds.
SEARCH_FIXATION = 0.275  # one candidate inspected in a visual search
SCENE_FIXATION = 0.330  # one look at a view, taking in the box against the points
COGNITIVE_CYCLE = 0.07  # the Model Human Processor's cognitive cycle: the verdict on what was seen
LOOK = SCENE_FIXATION + COGNITIVE_CYCLE
CHECK_VIEWS = {"assist": ("bird's-eye", "side", "front"), "draw": ("side",)}

# Seconds of each action kind of the tool (static/annotate: hotkeys.js, interact.js, proposals.js).
BASE_SECONDS = {
    # one-click: point at the object in the bird's-eye view and click (P + BB)
    "click": P + 2 * B,
    # a drag: point at the box / handle / edge / corner, press, point at where it goes, release
    # (P + B + P + B): moving a box, turning it by its round handle, moving an edge, drawing a
    # rectangle in draw mode
    "drag": 2 * (P + B),
    # one nudge press: move 5 cm, turn 1 degree, resize 5 cm (STEP, TURN in static/annotate/actions.js)
    "key": K,
    # accept a proposal: click the grey box to highlight it (P + BB), home to the keyboard, Enter
    # (static/annotate/proposals.js: "A click highlights one, Enter accepts it")
    "accept": P + 2 * B + H + K,
    # take the box the tracker carried: the frame key carried every box, Tab selects this one (K)
    "carry": K,
    # set the class: one number key (hotkeys.js "1 ... 8")
    "class": K,
    # change the frame: one key (→ or N); counted per frame, not per object
    "frame": K,
    # interpolate: K with the keyframe's box selected fills the frames between it and the track's
    # previous keyframe (static/annotate/tracks.js; the tool records it as one "carry" action)
    "interpolate": K,
    # confirm the track's interpolated boxes the worker checked and left as they were: Shift+K
    # (tracks.js confirm; one "key" action), counted as one keystroke like the other Shift keys here
    "confirm": K,
}

KINDS = tuple(BASE_SECONDS)

# Which hand-device an action starts and ends on (for homing, H).
DEVICE = {
    "click": ("mouse", "mouse"),
    "drag": ("mouse", "mouse"),
    "key": ("keys", "keys"),
    "accept": ("mouse", "keys"),  # its H is inside BASE_SECONDS
    "carry": ("keys", "keys"),
    "class": ("keys", "keys"),
    "frame": ("keys", "keys"),
    "interpolate": ("keys", "keys"),
    "confirm": ("keys", "keys"),
}


def _factor(profile) -> float:
    if profile is None:
        return 1.0
    return float(getattr(profile, "time_factor", profile))


def seconds(kind: str, profile=None) -> float:
    """Seconds of one action of ``kind`` (no M, no H) for ``profile`` (a Profile, a factor or None)."""
    try:
        base = BASE_SECONDS[kind]
    except KeyError:
        raise InputError(f"unknown action kind {kind!r}; expected one of {', '.join(KINDS)}") from None
    return base * _factor(profile)


def search_seconds(items: int, targets: int, shown: bool, profile=None) -> float:
    """Seconds to find the next object: one fixation where the tool shows it, else the expected
    candidates of a serial self-terminating search for one of ``targets`` among ``items``."""
    if shown:
        fixations = 1.0
    else:
        items, targets = max(int(items), 1), min(max(int(targets), 1), max(int(items), 1))
        fixations = (items + 1.0) / (targets + 1.0)
    return fixations * SEARCH_FIXATION * _factor(profile)


def check_seconds(made_by: str, profile=None) -> float:
    """Seconds to look a new box over in each view it needs (``CHECK_VIEWS``: "assist" or "draw")."""
    try:
        views = CHECK_VIEWS[made_by]
    except KeyError:
        raise InputError(f"unknown box origin {made_by!r}; expected one of {', '.join(CHECK_VIEWS)}") from None
    return len(views) * LOOK * _factor(profile)


class Clock:
    """Times a sequence of actions with the KLM's M and H placement.

    ``tick(kind, unit)`` returns the seconds of the next action: its base time, plus M when
    ``unit`` differs from the previous action's (a new object, a different key, any drag: each
    drag is aimed anew), plus H when the hand must move to the other device first.
    """

    def __init__(self, profile=None, hand: str = "mouse"):
        self.factor = _factor(profile)
        self.hand = hand
        self.unit: object = None

    def new_object(self) -> None:
        """The next action starts a new unit of work whatever it is (finding the object is thought)."""
        self.unit = None

    def tick(self, kind: str, unit=None, decisions: int = 1) -> float:
        """``decisions``: parameters the action sets by hand, each thought out (one M each)."""
        base = seconds(kind, 1.0)
        start, end = DEVICE[kind]
        extra = 0.0
        if unit is None or unit != self.unit or kind == "drag":
            extra += M * max(int(decisions), 1)
        if start != self.hand:
            extra += H
        self.hand, self.unit = end, unit
        return (base + extra) * self.factor
