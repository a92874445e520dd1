"""Matching two box sets and scoring one against the other, the paper's way: BEV IoU, with
IoU = 0 left out of the mean and STD and recall at IoU >= 0.5 over every object (the shared
protocol of ``sane.metrics``), so QA reports read like the benchmarks."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from sane.boxes import as_boxes
from sane.iou import bev_iou_matrix
from sane.metrics import summarize_ious
from sane.qa.records import Match


def match_boxes(boxes_a, boxes_b, min_iou: float = 0.0) -> Match:
    """Hungarian assignment maximising total BEV IoU; pairs kept at IoU > 0 and >= ``min_iou``."""
    a = as_boxes(boxes_a, name="boxes A")
    b = as_boxes(boxes_b, name="boxes B")
    empty = Match(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if a.shape[0] == 0 or b.shape[0] == 0:
        return empty
    iou = bev_iou_matrix(a, b)
    rows, cols = linear_sum_assignment(iou, maximize=True)
    vals = iou[rows, cols]
    keep = (vals > 0.0) & (vals >= min_iou)
    return Match(rows[keep].astype(np.int64), cols[keep].astype(np.int64), vals[keep])


def score_boxes(boxes, reference, min_iou: float = 0.0) -> np.ndarray:
    """(M,) IoU of each reference box with the box matched to it, 0 where none is."""
    ref = as_boxes(reference, name="reference boxes")
    out = np.zeros(ref.shape[0])
    m = match_boxes(boxes, ref, min_iou)
    out[m.cols] = m.ious
    return out


def summarize(ious) -> dict:
    """The paper's figures of a list of per-object IoUs (the shared protocol's rule)."""
    return summarize_ious(ious)


def summary_with_ious(ious) -> dict:
    """``summarize`` plus the IoUs themselves (a report lists every object's score)."""
    out = summarize(ious)
    out["ious"] = [float(v) for v in ious]
    return out
