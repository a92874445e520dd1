"""Guided tracking: carry annotated boxes from frame t to frame t+1 (the paper's second idea).

A Kalman filter per track predicts each box (in the world frame when poses exist, so ego motion
is not object motion); a greedy search moves it to where the points are (Algorithm 2);
backtracking keeps boxes from overlapping (Algorithm 3); a refinement search with a much smaller
padding polishes the result. Locked boxes never move and still block the others.
"""

from sane.tracking.backtrack import backtrack, resample_path
from sane.tracking.guided import METHODS, motion_only, track_next_frame
from sane.tracking.history import Observation
from sane.tracking.motion import MotionModel, predict_boxes
from sane.tracking.params import TrackingParams
from sane.tracking.search import SearchResult, greedy_search

__all__ = [
    "METHODS",
    "MotionModel",
    "Observation",
    "SearchResult",
    "TrackingParams",
    "backtrack",
    "greedy_search",
    "motion_only",
    "predict_boxes",
    "resample_path",
    "track_next_frame",
]
