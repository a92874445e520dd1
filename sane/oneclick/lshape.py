"""Search-based rectangle fitting (Zhang et al., "Efficient L-shape fitting for vehicle detection
using laser scanners", 2017), vectorised over every candidate heading at once.

A scanner sees one or two sides of an object. For each heading in [0, 90) degrees the points are
projected on the two rectangle axes and the heading is scored: ``closeness`` rewards points lying
on the two chosen edges (the best for partial views), ``variance`` rewards thin edges, ``area``
rewards the smallest rectangle. The best coarse angle is refined on an eight times finer grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CLOSENESS_D0 = 0.01  # metres: closeness stops rewarding points nearer an edge than this


@dataclass
class RectFit:
    """A rectangle in bird's-eye view: axes e1 = (cos t, sin t), e2 = (-sin t, cos t)."""

    theta: float  # radians in [0, pi/2)
    lo: np.ndarray  # (2,) min projection on e1, e2
    hi: np.ndarray  # (2,) max projection on e1, e2
    score: float

    @property
    def axes(self) -> np.ndarray:
        c, s = np.cos(self.theta), np.sin(self.theta)
        return np.array([[c, s], [-s, c]])

    @property
    def extent(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def centre(self) -> np.ndarray:
        return ((self.lo + self.hi) / 2.0) @ self.axes


def _edge_distances(c: np.ndarray, c_all: np.ndarray):
    """Distances (n, K) of projections ``c`` to the nearer of the two bounds of ``c_all``, the
    bound chosen per angle as the one the points hug (the smaller norm), as in Zhang et al."""
    cmax, cmin = c_all.max(axis=0), c_all.min(axis=0)
    to_max = cmax - c
    to_min = c - cmin
    use_max = np.einsum("ij,ij->j", to_max, to_max) < np.einsum("ij,ij->j", to_min, to_min)
    return np.where(use_max, to_max, to_min)


def _normalised(s: np.ndarray) -> np.ndarray:
    span = s.max() - s.min()
    return (s - s.min()) / span if span > 0 else np.zeros_like(s)


def _project(xy: np.ndarray, thetas: np.ndarray):
    cos, sin = np.cos(thetas), np.sin(thetas)
    return xy[:, 0:1] * cos + xy[:, 1:2] * sin, -xy[:, 0:1] * sin + xy[:, 1:2] * cos  # (n, K)


def _scores(xy: np.ndarray, thetas: np.ndarray, criterion: str, edge_xy: np.ndarray) -> np.ndarray:
    """Score per angle; closeness and variance score the ``edge_xy`` points against the bounds
    of all points ``xy``, area uses ``xy`` alone."""
    if "+" in criterion:  # a sum of criteria, each scaled to [0, 1] over the candidate angles
        return sum(_normalised(_scores(xy, thetas, c, edge_xy)) for c in criterion.split("+"))
    c1, c2 = _project(xy, thetas)
    if criterion == "area":
        return -(np.ptp(c1, axis=0) * np.ptp(c2, axis=0))
    e1, e2 = _project(edge_xy, thetas)
    d1 = _edge_distances(e1, c1)
    d2 = _edge_distances(e2, c2)
    if criterion == "closeness":
        d = np.maximum(np.minimum(d1, d2), CLOSENESS_D0)
        return (1.0 / d).sum(axis=0)
    # variance: points are assigned to their nearer edge; minus the sum of the two variances
    on1 = d1 < d2
    n1 = on1.sum(axis=0)
    n2 = edge_xy.shape[0] - n1
    s1 = np.where(on1, d1, 0.0)
    s2 = np.where(on1, 0.0, d2)
    v1 = np.where(n1 > 0, (s1**2).sum(0) / np.maximum(n1, 1) - (s1.sum(0) / np.maximum(n1, 1)) ** 2, 0.0)
    v2 = np.where(n2 > 0, (s2**2).sum(0) / np.maximum(n2, 1) - (s2.sum(0) / np.maximum(n2, 1)) ** 2, 0.0)
    return -(v1 + v2)


def fit_rectangle(xy, criterion: str = "closeness", step_deg: float = 1.0, edge_mask=None) -> RectFit:
    """Best rectangle around (n, 2) points. Needs at least one point; one point gives a 0x0 box.

    ``edge_mask`` picks the points that closeness and variance score; by default all points.
    """
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    centre = xy.mean(axis=0)
    q = xy - centre  # numerically kinder, and the scores do not depend on the origin
    edge = q if edge_mask is None or np.count_nonzero(edge_mask) < 3 else q[np.asarray(edge_mask)]
    if q.shape[0] < 3 or np.ptp(q, axis=0).max() < 1e-6:
        theta = 0.0
        scores_best = 0.0
    else:
        step = np.deg2rad(step_deg)
        coarse = np.arange(0.0, np.pi / 2.0, step)
        s = _scores(q, coarse, criterion, edge)
        best = coarse[int(np.argmax(s))]
        fine = best + np.linspace(-step, step, 17)
        s2 = _scores(q, fine, criterion, edge)
        k = int(np.argmax(s2))
        theta = float(np.mod(fine[k], np.pi / 2.0))
        scores_best = float(s2[k])
    return rectangle_at(xy, theta, scores_best)


def rectangle_at(xy, theta: float, score: float = 0.0) -> RectFit:
    """The tightest rectangle around (n, 2) points with its axes at angle ``theta``."""
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    theta = float(np.mod(theta, np.pi / 2.0))
    c, s = np.cos(theta), np.sin(theta)
    proj = xy @ np.array([[c, -s], [s, c]])  # columns: e1, e2
    return RectFit(theta, proj.min(axis=0), proj.max(axis=0), score)


def principal_angle(xy) -> float:
    """Direction (radians) of the largest spread of (n, 2) points: the heading of a bicycle,
    whose outline (wheels, rider) is a line rather than an L."""
    q = np.asarray(xy, dtype=np.float64)[:, :2]
    q = q - q.mean(axis=0)
    cov = q.T @ q
    w, v = np.linalg.eigh(cov)
    major = v[:, int(np.argmax(w))]
    return float(np.arctan2(major[1], major[0]))
