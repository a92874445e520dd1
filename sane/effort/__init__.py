"""The simulated annotator and the effort model: what it costs a person to box an object.

``policy`` decides what a simulated worker does with an object (see its docstring) and yields
``Step``s; ``costs`` times them (the keystroke-level model); ``profiles`` says how well and how fast
the worker sees and acts; ``operations`` are the tool's own edits. Drivers: ``sane.effort.run``
(offline, the engine gives the assists; ``python -m sane.bench effort``) and the platform's
``simulate_annotators`` (the HTTP API gives them). Importing this package loads no torch.
"""

from sane.effort.costs import BASE_SECONDS, KINDS, Clock, seconds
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
    perceive,
)
from sane.effort.profiles import PROFILES, Profile, get_profile

__all__ = [
    "ASSISTS",
    "BASE_SECONDS",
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
    "best_proposal",
    "choose_assist",
    "correct_steps",
    "draw_steps",
    "get_profile",
    "perceive",
    "seconds",
]
