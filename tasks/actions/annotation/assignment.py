"""An assignment as the tool sees it: which tools it enables, whether it is open, its frames."""

from __future__ import annotations

from django.utils import timezone

from sane.errors import InputError
from tasks.actions.annotation.errors import Closed, FeatureDisabled, NotFound
from tasks.configurations import configuration_name, features_for, trackers_for
from tasks.models import Assignment, Frame

OPEN_STATUSES = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS)
FEATURE_NAMES = {"draw": "Drawing", "oneclick": "One-click", "motion": "The motion-model tracker",
                 "guided": "Guided tracking", "proposals": "Proposals",
                 "tracks": "Track proposals"}


def tool_features(assignment: Assignment) -> list[str]:
    """Features the assignment's configuration enables (``tasks.configurations``): drawing always."""
    return list(features_for(assignment.tool_config))


def tool_trackers(assignment: Assignment) -> list[str]:
    """Trackers the configuration allows: ``copy`` always, ``motion`` and ``guided`` with their features."""
    return list(trackers_for(assignment.tool_config))


def _refusal(assignment: Assignment, what: str) -> FeatureDisabled:
    name = configuration_name(assignment.tool_config)
    return FeatureDisabled(f"{what} is not part of this assignment: its tool configuration is {name!r} "
                           f"({', '.join(tool_features(assignment))}).", configuration=name,
                           features=tool_features(assignment))


def require_feature(assignment: Assignment, feature: str, what: str | None = None) -> None:
    """FeatureDisabled (403) unless the configuration enables ``feature``; ``what`` names the refused
    action in the message (default: the feature)."""
    if feature not in tool_features(assignment):
        raise _refusal(assignment, what or FEATURE_NAMES.get(feature, feature))


def require_tracker(assignment: Assignment, method: str) -> None:
    """FeatureDisabled (403) unless the configuration allows the tracker ``method``."""
    if method not in tool_trackers(assignment):
        raise _refusal(assignment, f"The {method!r} tracker")


def is_open(assignment: Assignment) -> bool:
    return assignment.status in OPEN_STATUSES


def ensure_open(assignment: Assignment) -> None:
    if not is_open(assignment):
        when = f" on {assignment.submitted_at:%Y-%m-%d %H:%M} UTC" if assignment.submitted_at else ""
        raise Closed(f"This assignment is {assignment.get_status_display()}{when}: it can no longer be changed.")


def frame_indices(assignment: Assignment) -> list[int]:
    return list(range(assignment.task.frame_start, assignment.task.frame_end + 1))


def assignment_frames(assignment: Assignment):
    task = assignment.task
    return Frame.objects.filter(scene_id=task.scene_id, index__gte=task.frame_start,
                                index__lte=task.frame_end).order_by("index")


def frame_in_range(assignment: Assignment, index) -> Frame:
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise InputError(f"frame must be a frame index, got {index!r}") from None
    task = assignment.task
    if not task.frame_start <= index <= task.frame_end:
        raise NotFound(f"frame {index} is not part of this assignment (frames {task.frame_start}-{task.frame_end})")
    frame = Frame.objects.filter(scene_id=task.scene_id, index=index).first()
    if frame is None:
        raise NotFound(f"frame {index} does not exist in this scene")
    return frame


def open_assignment(assignment: Assignment) -> Assignment:
    """The annotator opened the tool: an assigned assignment is now in progress."""
    if assignment.status == Assignment.Status.ASSIGNED:
        now = timezone.now()
        Assignment.objects.filter(pk=assignment.pk, status=Assignment.Status.ASSIGNED).update(
            status=Assignment.Status.IN_PROGRESS, started_at=now)
        assignment.status, assignment.started_at = Assignment.Status.IN_PROGRESS, now
    return assignment
