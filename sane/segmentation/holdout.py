"""Which frames a project holds back from training, to judge its models on.

A frame is held back by a hash of its key and the project's seed, not by drawing from the whole
list: adding frames (a project grows every day) never moves an existing frame between the
training and the held-back sets, so a model is never judged on frames an earlier model trained on.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

from sane.errors import InputError


def hold_value(key: str, seed) -> float:
    """The key's position in [0, 1): the first 8 bytes of sha256(f"{seed}:{key}") over 2**64."""
    digest = hashlib.sha256(f"{seed}:{key}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def held_back(keys: Iterable[str], share: float, seed) -> set[str]:
    """The keys held back: those whose ``hold_value`` is below ``share``.

    With two keys or more, at least one is held when ``share > 0`` (the lowest value) and at least
    one is left for training (the highest stays out): a small project still gets judged. These two
    fix-ups only act while the rule alone would hold none or all of the keys.
    """
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= float(share) < 1.0:
        raise InputError(f"the held-back share must be a number in [0, 1), got {share!r}")
    values = {str(k): hold_value(str(k), seed) for k in keys}
    held = {k for k, u in values.items() if u < share}
    if len(values) >= 2 and share > 0:
        if not held:
            held = {min(values, key=values.get)}
        elif len(held) == len(values):
            held.discard(max(values, key=values.get))
    return held
