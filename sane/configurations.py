"""The tool configurations of the paper's ablation (Table 2): which assists a worker may use.

The single source for the platform (which enforces them in the API and the tool), the simulated
annotators and the effort benchmark (``sane.effort``), so all three mean the same thing by
"motion" or "full". Features:

- ``draw``: draw a box by hand, edit it with keys and drags (always on);
- ``oneclick``: click one point of an object, get its box;
- ``motion``: the motion-model tracker carries boxes to the next frame;
- ``guided``: guided tracking (motion model, search over the points, backtracking);
- ``proposals``: precomputed boxes to accept;
- ``tracks``: whole tracks pre-labelled offboard (``sane.autolabel``) to accept on all their frames.

Every configuration can carry a box to the next frame by copying it (the paper's baseline has
"copy to the next frame"), so ``copy`` is always among its trackers.
"""

from __future__ import annotations

from sane.errors import InputError

FEATURES = ("draw", "oneclick", "motion", "guided", "proposals", "tracks")

CONFIGURATIONS = {
    "baseline": ("draw",),
    "oneclick": ("draw", "oneclick"),
    "motion": ("draw", "motion"),
    "guided": ("draw", "motion", "guided"),
    "full": ("draw", "oneclick", "motion", "guided", "proposals"),
    "auto": ("draw", "oneclick", "motion", "guided", "proposals", "tracks"),  # not in the paper (issue 29)
}

TRACKERS = ("copy", "motion", "guided")  # sane.tracking.METHODS, weakest first


def features_of(name: str) -> tuple[str, ...]:
    """The features of configuration ``name``; InputError for a name not in CONFIGURATIONS."""
    try:
        return CONFIGURATIONS[name]
    except (KeyError, TypeError):
        raise InputError(
            f"unknown tool configuration {name!r}; expected one of {', '.join(CONFIGURATIONS)}"
        ) from None


def trackers_of(features) -> tuple[str, ...]:
    """Trackers a worker with ``features`` may use, weakest first: copy always, then motion, guided."""
    feats = set(features)
    return tuple(t for t in TRACKERS if t == "copy" or t in feats)


def best_tracker(features) -> str:
    """The strongest tracker of ``features``: what a worker picks when the tool offers several."""
    return trackers_of(features)[-1]
