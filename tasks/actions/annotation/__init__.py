"""What the annotation tool writes and asks: versioned boxes, events, settings, the engine, submit.

One module per idea; this package re-exports the names the API and views use (``act.create_box``).
"""

from tasks.actions.annotation.assignment import (
    OPEN_STATUSES,
    assignment_frames,
    ensure_open,
    frame_in_range,
    frame_indices,
    is_open,
    open_assignment,
    require_feature,
    require_tracker,
    tool_features,
    tool_trackers,
)
from tasks.actions.annotation.batch import apply_batch
from tasks.actions.annotation.boxes import (
    EDITABLE,
    MAX_SIZE,
    MIN_SIZE,
    box_state,
    clean_class,
    clean_geometry,
    clean_track_id,
    create_box,
    delete_box,
    get_box,
    list_boxes,
    next_track_id,
    update_box,
)
from tasks.actions.annotation.carry import (
    CARRY_REASONS,
    INTERPOLATION_METHODS,
    carry_limits,
    carry_to_task_end,
    interpolate_track,
    track_size_of,
)
from tasks.actions.annotation.contexts import (
    CONTEXT_CACHE_SIZE,
    cached_frame_count,
    clear_context_cache,
    context_cache_size,
    frame_context,
    warm_frame,
)
from tasks.actions.annotation.engine import (
    DIRECTIONS,
    check_track_size,
    estimate_box_height,
    frame_proposals,
    one_click_at,
    oneclick_params,
    refit_box,
    scene_frame,
    scene_frame_note,
    track_to_next,
    tracking_params,
)
from tasks.actions.annotation.errors import AnnotationError, Closed, Conflict, FeatureDisabled, NotFound
from tasks.actions.annotation.events import clean_events, record_events
from tasks.actions.annotation.images import clean_pixel, frame_image_for, image_click_at, image_of
from tasks.actions.annotation.settings import (
    SETTING_RULES,
    TRACKERS,
    clean_settings,
    default_settings,
    save_tool_settings,
    tool_settings,
)
from tasks.actions.annotation.submit import submit
from tasks.actions.annotation.track_decisions import TRACK_EVENT_KINDS, track_decisions, with_decisions
from tasks.actions.annotation.track_proposals import track_proposals
from tasks.configurations import FEATURES
from tasks.timing import IDLE_AFTER_S, active_seconds, object_times, timing_summary

__all__ = [
    "FEATURES", "OPEN_STATUSES", "assignment_frames", "ensure_open", "frame_in_range", "frame_indices", "is_open",
    "open_assignment", "require_feature", "require_tracker", "tool_features", "tool_trackers", "apply_batch",
    "EDITABLE", "MAX_SIZE", "MIN_SIZE",
    "box_state", "clean_class", "clean_geometry", "clean_track_id", "create_box", "delete_box", "get_box",
    "list_boxes", "next_track_id", "update_box", "CONTEXT_CACHE_SIZE", "context_cache_size",
    "cached_frame_count", "clear_context_cache",
    "estimate_box_height", "frame_context", "frame_proposals", "one_click_at", "oneclick_params", "refit_box",
    "track_to_next", "tracking_params", "CARRY_REASONS", "DIRECTIONS", "INTERPOLATION_METHODS", "carry_limits",
    "carry_to_task_end", "interpolate_track", "track_size_of", "AnnotationError", "Closed", "Conflict",
    "FeatureDisabled", "NotFound",
    "clean_events", "record_events", "SETTING_RULES", "TRACKERS", "clean_settings", "default_settings",
    "save_tool_settings", "tool_settings", "submit", "IDLE_AFTER_S", "active_seconds", "object_times",
    "timing_summary", "warm_frame", "check_track_size", "clean_pixel", "frame_image_for", "image_click_at",
    "image_of", "scene_frame", "scene_frame_note", "track_proposals", "TRACK_EVENT_KINDS", "track_decisions",
    "with_decisions",
]
