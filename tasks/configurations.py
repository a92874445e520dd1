"""An assignment's tool configuration as the platform reads it: ``sane.configurations`` is the single source.

``Assignment.tool_config`` holds a configuration name (``baseline``, ``oneclick``, ``motion``,
``guided``, ``full``, ``auto``). Values written before configurations had names are still read:

- ``all`` or empty: ``full``; ``manual``, ``none``: ``baseline``;
- feature lists joined by ``+`` (or commas, spaces), e.g. ``oneclick+tracking``; the old feature
  ``tracking`` is ``motion`` + ``guided``. A list naming exactly a configuration's features is that
  configuration; any other list keeps its features in ``FEATURES`` order (``draw+oneclick+proposals``).

Words the tool does not know enable nothing (the tool falls back to drawing by hand, so an odd
value can never enable more than was asked), and the value is shown as it was written in reports,
so the odd value stays visible instead of silently joining the baseline.
"""

from __future__ import annotations

import re

from sane.configurations import CONFIGURATIONS, FEATURES, features_of, trackers_of
from sane.errors import InputError

__all__ = ["CONFIGURATIONS", "DEFAULT_CONFIGURATION", "FEATURES", "clean_configuration_list", "configuration_name",
           "configuration_order", "features_for", "features_of", "trackers_for", "trackers_of"]

DEFAULT_CONFIGURATION = "full"  # a project without an active experiment
LEGACY_NAMES = {"": "full", "all": "full", "manual": "baseline", "none": "baseline"}
LEGACY_FEATURES = {"tracking": ("motion", "guided")}


def _words(value) -> tuple[str, list[str]]:
    text = str(value or "").strip().lower()
    return text, [w for w in re.split(r"[+,\s]+", text) if w]


def features_for(value) -> tuple:
    """The features a stored ``tool_config`` value enables, in ``FEATURES`` order (``draw`` always)."""
    text, words = _words(value)
    name = LEGACY_NAMES.get(text, text)
    if name in CONFIGURATIONS:
        return features_of(name)
    asked = {"draw"}
    for w in words:
        asked.update(LEGACY_FEATURES.get(w, (w,)))
    return tuple(f for f in FEATURES if f in asked)


def configuration_name(value) -> str:
    """The configuration a stored value names, for the tool and the reports: a configuration name,
    the enabled features joined by ``+`` when they make no named configuration, or the value as
    written when it holds words the tool does not know."""
    text, words = _words(value)
    name = LEGACY_NAMES.get(text, text)
    if name in CONFIGURATIONS:
        return name
    known = set(FEATURES) | set(LEGACY_FEATURES)
    if any(w not in known for w in words):
        return str(value).strip()
    features = features_for(value)
    for config, enabled in CONFIGURATIONS.items():
        if set(enabled) == set(features):
            return config
    return "+".join(features)


def trackers_for(value) -> tuple:
    """The trackers a stored value allows (``copy`` always)."""
    return trackers_of(features_for(value))


def clean_configuration_list(value) -> list[str]:
    """An experiment's configurations: a non-empty list (or a comma-separated text) of distinct
    configuration names, in order; InputError otherwise."""
    if isinstance(value, str):
        value = [v for v in re.split(r"[,\s]+", value.strip()) if v]
    if not isinstance(value, (list, tuple)) or not value:
        raise InputError(f"name at least one tool configuration of {list(CONFIGURATIONS)}")
    names = [str(v).strip().lower() for v in value]
    unknown = [n for n in names if n not in CONFIGURATIONS]
    if unknown:
        raise InputError(f"unknown tool configuration(s) {unknown}; known: {list(CONFIGURATIONS)}")
    if len(set(names)) != len(names):
        raise InputError(f"each configuration may appear once, got {names}")
    return names


def configuration_order(name: str) -> tuple:
    """Sort key: the named configurations in the paper's order (baseline ... full), then the rest by name."""
    order = list(CONFIGURATIONS)
    return (order.index(name), "") if name in order else (len(order), name)
