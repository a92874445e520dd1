"""The consensus box of a cluster, by robust statistics: the trust-weighted median of each
parameter, so one outlier of three cannot move it, and a heading blind to pi flips (a box drawn
front-to-back is the same footprint). Two boxes have no outlier to resist: they are combined by
their trust-weighted mean (a median of two would take the more trusted box whole)."""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes, wrap_yaw
from sane.errors import InputError


def weighted_median(values, weights=None) -> float:
    """Weighted median; when the cumulative weight hits exactly one half, the two middle values
    are averaged (so two equal workers give their mean, not the lower one)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise InputError("weighted_median of no values")
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != v.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise InputError("weights must be finite, non-negative and one per value")
    if w.sum() <= 0:
        w = np.ones_like(v)
    v, w = v[w > 0], w[w > 0]  # a weightless value cannot be the median
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    c = np.cumsum(w)
    half = 0.5 * c[-1]
    k = int(np.searchsorted(c, half - 1e-12 * c[-1]))
    if k + 1 < v.size and abs(c[k] - half) <= 1e-12 * c[-1]:
        return float(0.5 * (v[k] + v[k + 1]))
    return float(v[k])


def combine(values, weights=None) -> float:
    """The centre of one parameter: the weighted mean of one or two values, else the weighted median."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise InputError("combine of no values")
    if v.size > 2:
        return weighted_median(v, weights)
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != v.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise InputError("weights must be finite, non-negative and one per value")
    if w.sum() <= 0:
        w = np.ones_like(v)
    return float(np.average(v, weights=w))


def consensus_yaw(yaws, weights=None) -> float:
    """Robust heading of boxes that may be drawn front-to-back (yaw + pi is the same footprint).

    The axis is the weighted circular medoid of the doubled angles refined by the weighted median
    of the members' offsets folded to [-pi/2, pi/2); the direction along it is the weighted vote.
    """
    y = wrap_yaw(np.asarray(yaws, dtype=np.float64).reshape(-1))
    if y.size == 0:
        raise InputError("consensus_yaw of no angles")
    w = np.ones_like(y) if weights is None else np.maximum(np.asarray(weights, dtype=np.float64), 0.0)
    if w.sum() <= 0:
        w = np.ones_like(y)
    doubled = 2.0 * y
    cost = np.abs(wrap_yaw(doubled[:, None] - doubled[None, :])) @ w
    ref = y[int(np.argmin(cost))]
    off = wrap_yaw(y - ref)
    folded = off - np.pi * np.round(off / np.pi)  # in [-pi/2, pi/2]
    backwards = np.abs(off) > np.pi / 2
    axis = ref + combine(folded, w)
    if w[backwards].sum() > w[~backwards].sum():
        axis += np.pi
    return float(wrap_yaw(axis))


def consensus_box(boxes, weights=None) -> np.ndarray:
    """(7,) consensus of (K, 7) boxes: per parameter the weighted median (the weighted mean of two,
    ``combine``), yaw by ``consensus_yaw``."""
    b = as_boxes(boxes, name="cluster boxes")
    if b.shape[0] == 0:
        raise InputError("consensus_box of no boxes")
    w = np.ones(b.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    out = np.array([combine(b[:, k], w) for k in range(6)] + [consensus_yaw(b[:, 6], w)])
    return out
