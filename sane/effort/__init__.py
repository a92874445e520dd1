"""The simulated annotator and the effort model: what it costs a person to box an object.

``perception`` says what a simulated worker believes of an object from its points; ``policy``
decides what they do with it (see its docstring) and yields ``Step``s; ``costs`` times them and the
looking (the keystroke-level model, fixation times); ``paper`` holds the paper's seconds and the one
time scale; ``profiles`` says how well and how fast
the worker sees and acts; ``operations`` are the tool's own edits. Drivers: ``sane.effort.run``
(offline, the engine gives the assists; ``python -m sane.bench effort``) and the platform's
``simulate_annotators`` (the HTTP API gives them). Importing this package loads no torch.
"""

from sane.effort.costs import BASE_SECONDS, KINDS, Clock, seconds
from sane.effort.perception import Belief, believe, perceive, reconcile
from sane.effort.policy import (
    ASSISTS,
    DEFAULT_BUDGET,
    DEFAULT_TARGET,
    PROPOSAL_ACCEPT_IOU,
    ObjectTrace,
    Step,
    annotate_object,
    best_proposal,
    choose_assist,
    correct_steps,
    draw_steps,
)
from sane.effort.profiles import PROFILES, Profile, get_profile

__all__ = [
    "ASSISTS",
    "BASE_SECONDS",
    "Belief",
    "DEFAULT_BUDGET",
    "DEFAULT_TARGET",
    "KINDS",
    "PROFILES",
    "PROPOSAL_ACCEPT_IOU",
    "Clock",
    "ObjectTrace",
    "Profile",
    "Step",
    "annotate_object",
    "believe",
    "best_proposal",
    "choose_assist",
    "correct_steps",
    "draw_steps",
    "get_profile",
    "perceive",
    "reconcile",
    "seconds",
]
