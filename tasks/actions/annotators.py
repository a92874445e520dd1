"""Writes to the work's annotator identities: made, renamed, trusted, blocked, marked simulated.

The crowd calls these (its workers point at an ``Annotator``); the work only reads the rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from tasks.models import Annotator


def ensure_annotator(annotator: Annotator | None, label: str) -> Annotator:
    """The given identity, renamed to ``label`` if needed, or a new one."""
    label = (label or "")[:200]
    if annotator is None:
        return Annotator.objects.create(label=label)
    if annotator.label != label:
        Annotator.objects.filter(pk=annotator.pk).update(label=label)
        annotator.label = label
    return annotator


def set_trust(trust: Mapping[int, float]) -> None:
    """Annotator id -> new trust in 0..1."""
    for pk, value in trust.items():
        if not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"trust {value!r} of annotator {pk} is outside 0..1")
    for pk, value in trust.items():
        Annotator.objects.filter(pk=pk).update(trust=float(value))


def set_blocked(annotator_ids: Iterable[int], blocked: bool, reason: str = "") -> int:
    """Block (or unblock) annotators: a blocked one can open no assignment. Returns rows changed."""
    return Annotator.objects.filter(pk__in=list(annotator_ids)).update(
        blocked=bool(blocked), blocked_reason=(reason if blocked else "")[:500])


def set_simulated(annotator_ids: Iterable[int], simulated: bool = True, skilled: bool | None = None) -> int:
    """Mark annotators as simulated (a program such as ``simulate_annotators``, not a person), or as
    people again; the reports mark them. ``skilled`` (when given) also sets their group. Returns rows changed."""
    fields = {"simulated": bool(simulated)}
    if skilled is not None:
        fields["skilled"] = bool(skilled)
    return Annotator.objects.filter(pk__in=list(annotator_ids)).update(**fields)


def set_skilled(annotator_ids: Iterable[int], skilled: bool = True) -> int:
    """Count annotators in the skilled group of the reports (Tables 1-3), or in the crowd again."""
    return Annotator.objects.filter(pk__in=list(annotator_ids)).update(skilled=bool(skilled))
