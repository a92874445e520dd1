"""Per-frame detections for the offboard pipeline: the proposals and their learned score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.proposals import get_scorer, propose_frame


@dataclass
class Detections:
    """One frame's detections: (K, 7) boxes in its LiDAR frame, classes, scores, points inside, and
    the indices of each one's own points in the frame (the segmented object, no ground; None when
    the detections came without them)."""

    boxes: np.ndarray
    classes: list[str]
    scores: np.ndarray
    counts: np.ndarray
    members: list | None = None

    def __len__(self) -> int:
        return int(self.boxes.shape[0])


def detect_frame(points: np.ndarray, scorer=None, sensor=None) -> Detections:
    """The frame's proposals (``sane.proposals.propose_frame``), scored by ``scorer`` (a segmenter;
    None: the default learned scorer)."""
    prop = propose_frame(points, scorer=scorer if scorer is not None else get_scorer(), sensor=sensor)
    return Detections(np.asarray(prop.boxes, dtype=np.float64).reshape(-1, 7), list(prop.classes),
                      np.asarray(prop.scores, dtype=np.float64), np.asarray(prop.point_counts, dtype=np.int64),
                      list(prop.members))
