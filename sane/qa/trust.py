"""A worker's trust: one number carried from task to task, so the consensus leans on the workers
who were right before. Evidence is a task's gold and agreement summaries, reduced to one quality."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def quality(summary: Mapping | None) -> float | None:
    """One number in [0, 1] for ranking and trust: the mean of mean IoU and recall@0.5."""
    if not summary or not summary.get("objects"):
        return None
    return 0.5 * (float(summary["mean_iou"]) + float(summary["recall_50"]))


def trust_update(prior: float, gold: Mapping | None = None, agreement: Mapping | None = None,
                 rate: float = 0.3, gold_weight: float = 0.7) -> float:
    """Move a worker's trust towards the evidence of one task (gold counts more than agreement).

    An exponential moving average: a single task cannot make or break a worker, a run of them can.
    """
    q_gold, q_agree = quality(gold), quality(agreement)
    if q_gold is None and q_agree is None:
        return float(prior)
    if q_gold is None:
        evidence = q_agree
    elif q_agree is None:
        evidence = q_gold
    else:
        evidence = gold_weight * q_gold + (1.0 - gold_weight) * q_agree
    return float(np.clip((1.0 - rate) * prior + rate * evidence, 0.0, 1.0))
