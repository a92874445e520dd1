"""How far a worker's gold score can be trusted: a score over 2 gold objects says little, so every
gold summary carries the number of objects it rests on and 95 % intervals — Wilson's for recall@0.5
(a share of objects; sound for small counts and for 0 % or 100 %), a percentile bootstrap for the mean
IoU (the paper's rule: over objects with IoU > 0), seeded so a report is the same every time."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5th percentile
RESAMPLES = 1000
SEED = 20260105
MIN_GOLD_OBJECTS = 10  # below this many gold objects a gold score is flagged as resting on too few


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of a share ``successes / n``; None when ``n`` is 0."""
    if n <= 0:
        return None
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the interval always holds p; rounding can leave 1 - 1e-16 as the top of an all-success share
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def bootstrap_mean_iou(ious, resamples: int = RESAMPLES, seed: int = SEED) -> tuple[float, float] | None:
    """95 % percentile-bootstrap interval of the mean IoU over IoU > 0; None with no positive IoU."""
    a = np.asarray(ious, dtype=np.float64).reshape(-1)
    if not (a > 0).any():
        return None
    rng = np.random.default_rng(seed)
    samples = a[rng.integers(0, a.size, size=(resamples, a.size))]
    positive = samples > 0
    counts = positive.sum(axis=1)
    keep = counts > 0
    means = (np.where(positive, samples, 0.0).sum(axis=1)[keep] / counts[keep])
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def score_confidence(ious, min_objects: int = MIN_GOLD_OBJECTS) -> dict:
    """{"objects", "recall_50_ci", "mean_iou_ci", "enough"} of a list of per-object IoUs."""
    a = np.asarray(ious, dtype=np.float64).reshape(-1)
    n = int(a.size)
    recall = wilson_interval(int((a >= 0.5).sum()), n)
    mean = bootstrap_mean_iou(a)
    return {"objects": n, "recall_50_ci": None if recall is None else [recall[0], recall[1]],
            "mean_iou_ci": None if mean is None else [mean[0], mean[1]], "enough": n >= min_objects,
            "min_objects": int(min_objects)}
