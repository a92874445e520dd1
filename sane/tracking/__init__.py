"""Guided tracking: carry annotated boxes from frame t to frame t+1 (the paper's second idea).

A Kalman filter per track predicts each box (in the world frame when poses exist, so ego motion
is not object motion); a greedy search moves it to where the points are (Algorithm 2);
backtracking keeps boxes from overlapping (Algorithm 3); a refinement search with a much smaller
padding polishes the result; the heading is re-fitted on the tracked points at every step. Locked
boxes never move and still block the others.

Beyond one step: ``carry_to_end`` (frame by frame, forward or backward, until each track stops,
with the reason), ``interpolate_boxes`` (fill the frames between two keyframes), and one size per
track (``track_size``, ``apply_track_size``); a new box of a track takes its front from the track's
other boxes (``track_front``). Without ego poses all of it runs in the sensor frame, and says so
(``motion_frame``, ``sane.tracking.egoframe``).
"""

from sane.tracking.backtrack import backtrack, resample_path
from sane.tracking.carry import STOP_REASONS, CarryResult, carry_to_end
from sane.tracking.egoframe import SENSOR, WORLD, motion_frame
from sane.tracking.front import track_front
from sane.tracking.guided import METHODS, StepInfo, guide_boxes, motion_only, track_next_frame
from sane.tracking.heading import fit_heading, travel_heading
from sane.tracking.history import Observation
from sane.tracking.interpolate import InterpolationResult, interpolate_boxes, interpolate_path
from sane.tracking.motion import MotionModel, Prediction, predict_boxes, predict_tracks
from sane.tracking.params import TrackingParams
from sane.tracking.search import SearchResult, greedy_search
from sane.tracking.size import apply_track_size, box_point_counts, track_size

__all__ = [
    "METHODS",
    "SENSOR",
    "STOP_REASONS",
    "WORLD",
    "CarryResult",
    "InterpolationResult",
    "MotionModel",
    "Observation",
    "Prediction",
    "SearchResult",
    "StepInfo",
    "TrackingParams",
    "apply_track_size",
    "backtrack",
    "box_point_counts",
    "carry_to_end",
    "fit_heading",
    "greedy_search",
    "guide_boxes",
    "interpolate_boxes",
    "interpolate_path",
    "motion_frame",
    "motion_only",
    "predict_boxes",
    "predict_tracks",
    "resample_path",
    "track_front",
    "track_next_frame",
    "track_size",
    "travel_heading",
]
