"""Per-annotator tool settings, kept across assignments, over the project's defaults."""

from __future__ import annotations

import math

from django.db import transaction

from sane.errors import InputError
from sane.oneclick import OneClickParams
from tasks.actions.annotation.assignment import require_tracker, tool_trackers
from tasks.models import Assignment, ToolSettings

TRACKERS = ("copy", "motion", "guided")


def default_settings(assignment: Assignment) -> dict:
    project = assignment.task.scene.project
    radius = float(project.oneclick_params.get("radius", OneClickParams().radius)) if project.oneclick_params else \
        OneClickParams().radius
    return {"oneclick_radius": radius, "tracker": project.default_tracker or "guided", "point_size": 2.0,
            "color_mode": "height", "show_proposals": True, "show_unlikely_proposals": False}


SETTING_RULES = {
    "oneclick_radius": (float, 0.1, 2.0),
    "point_size": (float, 0.5, 8.0),
    "tracker": (str, TRACKERS, None),
    "color_mode": (str, ("height", "intensity"), None),
    "show_proposals": (bool, None, None),
    "show_unlikely_proposals": (bool, None, None),
}


def clean_settings(changes: dict) -> dict:
    out = {}
    for name, value in (changes or {}).items():
        if name not in SETTING_RULES:
            raise InputError(f"unknown setting {name!r}; known: {sorted(SETTING_RULES)}")
        kind, lo, hi = SETTING_RULES[name]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not lo <= value <= hi:
                raise InputError(f"{name} must be a number between {lo} and {hi}, got {value!r}")
            value = float(value)
        elif kind is str:
            if value not in lo:
                raise InputError(f"{name} must be one of {list(lo)}, got {value!r}")
        elif not isinstance(value, bool):
            raise InputError(f"{name} must be true or false, got {value!r}")
        out[name] = value
    return out


def _settings_row(assignment: Assignment, create: bool):
    if assignment.annotator_id:
        owner = {"annotator_id": assignment.annotator_id}
    elif assignment.user_id:
        owner = {"user_id": assignment.user_id}
    else:
        owner = {"assignment_id": assignment.pk}
    if create:
        return ToolSettings.objects.get_or_create(**owner)[0]
    return ToolSettings.objects.filter(**owner).first()


def tool_settings(assignment: Assignment) -> dict:
    """The annotator's settings (kept per annotator, across assignments) over the project's defaults."""
    row = _settings_row(assignment, create=False)
    out = default_settings(assignment)
    if row is not None:
        out.update({k: v for k, v in row.data.items() if k in SETTING_RULES})
    allowed = tool_trackers(assignment)
    if out["tracker"] not in allowed:  # kept from another assignment, or the project's default
        out["tracker"] = allowed[-1]  # the most capable tracker this configuration allows
    return out


@transaction.atomic
def save_tool_settings(assignment: Assignment, changes: dict) -> dict:
    clean = clean_settings(changes)
    if "tracker" in clean:
        require_tracker(assignment, clean["tracker"])
    row = _settings_row(assignment, create=True)
    row = ToolSettings.objects.select_for_update().get(pk=row.pk)
    row.data = {**row.data, **clean}
    row.save()
    return tool_settings(assignment)
