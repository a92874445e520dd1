"""The UI's "re-fit" and "estimate height" on a box the user placed or moved: the user's box is
the evidence here (its points, its heading, its size), and there may be no frame context at all,
so the ground comes from a local RANSAC plane when none is given."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sane.boxes import as_boxes, to_box_frame
from sane.errors import InputError
from sane.ground import GroundModel
from sane.oneclick.compare import better_fit
from sane.oneclick.context import RangeImage
from sane.oneclick.fit import fit_cluster, ground_under
from sane.oneclick.params import OneClickParams, SizePrior
from sane.planes import fit_plane_ransac, plane_height_at


def _ransac_ground_near(points: np.ndarray, box: np.ndarray):
    """Local ground plane from the lowest points around a box's footprint (no ground model)."""
    local = to_box_frame(points, box)
    ring = (np.abs(local[:, 0]) <= box[3] / 2 + 2.0) & (np.abs(local[:, 1]) <= box[4] / 2 + 2.0)
    z = points[ring, 2]
    if z.size < 3:
        return None
    low = points[ring][z <= np.percentile(z, 30)]
    plane, inliers = fit_plane_ransac(low)
    if plane is None or inliers.sum() < 3 or plane[2] < 0.9:  # a tilted "ground" is a wall
        return None
    return plane


def estimate_height(points, box, ground=None, ground_tol: float = 0.2, max_height: float = 5.0) -> np.ndarray:
    """The box with its bottom on the ground and its top at the highest point above its footprint.

    ``ground``: a GroundModel, a plane (a, b, c, d), a ground height, or None (a RANSAC plane
    through the lowest points around the box). Returns a new (7,) box; the footprint is kept.
    """
    b = as_boxes(box, name="box")[0]
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    p = p[np.all(np.isfinite(p[:, :3]), axis=1), :3]
    if ground is None:
        ground = _ransac_ground_near(p, b)
    local = to_box_frame(p, b)
    inside = (np.abs(local[:, 0]) <= b[3] / 2) & (np.abs(local[:, 1]) <= b[4] / 2)
    if ground is None:  # no plane: the lowest point of the footprint is the best we have
        if not inside.any():
            return b
        bottom = float(p[inside, 2].min())
    else:
        bottom = ground_under(b, ground)
    z = p[inside, 2]
    z = z[(z > bottom + ground_tol) & (z < bottom + max_height)]
    if z.size == 0:
        out = b.copy()
        out[2] = bottom + b[5] / 2.0
        return out
    top = float(z.max())
    out = b.copy()
    out[2], out[5] = (top + bottom) / 2.0, top - bottom
    return out


def _ground_model(region: np.ndarray, p: np.ndarray, hint, ground):
    """The ground a re-fit stands on, as a GroundModel: the given one; a plane (a, b, c, d) or a
    height dressed as one; else a RANSAC plane near the box, else the hint's bottom, else the
    lowest point; None when there is nothing at all."""
    if isinstance(ground, GroundModel):
        return ground
    if ground is not None:
        g = np.asarray(ground, dtype=np.float64)
        return _PlaneGround(g if g.shape == (4,) else np.array([0, 0, 1.0, -float(g)]))
    ref = hint if hint is not None else (np.r_[p.mean(axis=0), 1, 1, 1, 0] if p.size else None)
    plane = _ransac_ground_near(region, ref) if ref is not None else None
    if plane is not None:
        return _PlaneGround(plane)
    if hint is not None:
        return _PlaneGround(np.array([0, 0, 1.0, -(hint[2] - hint[5] / 2)]))
    if p.size:
        return _PlaneGround(np.array([0, 0, 1.0, -p[:, 2].min()]))
    return None


def _clean_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    return p[np.all(np.isfinite(p[:, :3]), axis=1), :3]


FACELESS_STEPS = 10  # mean-shift steps of a faceless re-fit (it settles in 2-4)


def _faceless(p: np.ndarray, hint: np.ndarray, prm: OneClickParams) -> bool:
    """Whether a box and the points around it are too small to show faces (a person, a rider):
    the box's and the points' extents along their own axes all under ``refit_faceless_length``
    (the longer side) and ``refit_faceless_width`` (the shorter one; a car's front is a face)."""
    if prm.refit_faceless_length <= 0:
        return False
    q = p[:, :2] - p[:, :2].mean(axis=0)
    _, axes = np.linalg.eigh(q.T @ q)
    spread = q @ axes
    seen = np.sort(spread.max(axis=0) - spread.min(axis=0))
    size = np.sort(hint[3:5])
    return bool(max(size[1], seen[1]) < prm.refit_faceless_length and max(size[0], seen[0]) < prm.refit_faceless_width)


def _centre_faceless(p: np.ndarray, hint: np.ndarray, ground_model, prm: OneClickParams) -> np.ndarray:
    """The hint with its heading and footprint size kept, centred on its points (just behind
    their mean, as one-click centres a person: the mean of what the footprint holds, step by step,
    so a second person in the margin beside it does not pull it over), its bottom on the ground
    and its top at the highest point over the new footprint."""
    box = hint.copy()
    for _ in range(FACELESS_STEPS):  # to the mean of the points the footprint holds, until it stays
        local = to_box_frame(p, box)
        over = (np.abs(local[:, 0]) <= box[3] / 2) & (np.abs(local[:, 1]) <= box[4] / 2)
        if not over.any():
            break
        mean_xy = p[over, :2].mean(axis=0)
        sight = mean_xy / max(float(np.linalg.norm(mean_xy)), 1e-6)
        step = mean_xy + prm.person_centre_behind * sight - box[:2]
        box[:2] += step
        if float(np.hypot(*step)) < 0.01:
            break
    bottom = ground_under(box, ground_model) if ground_model is not None else float(p[:, 2].min())
    local = to_box_frame(p, box)
    over = (np.abs(local[:, 0]) <= box[3] / 2) & (np.abs(local[:, 1]) <= box[4] / 2)
    top = float(p[over, 2].max()) if over.any() else bottom + hint[5]
    top = max(top, bottom + 0.1)
    box[2], box[5] = (top + bottom) / 2.0, top - bottom
    return box


def fit_box_to_points(points, hint_box=None, ground=None, class_name: str | None = None,
                      params: OneClickParams | None = None, margin: float = 0.3,
                      visibility: RangeImage | None = None) -> np.ndarray:
    """Re-fit a box to the points it holds (the UI's "re-fit" on a box the user moved).

    With ``hint_box`` the points inside it (grown by ``margin``) are used, its heading picks which
    fitted axis is the length, and its size is the prior a partly seen object grows to; a short
    box over points that show no faces (``OneClickParams.refit_faceless_length``) keeps its
    heading and size and is only centred on them. Without a hint, every given point is the
    object. ``ground`` as in ``estimate_height``. Returns (7,).
    """
    prm = params or OneClickParams()
    p = _clean_points(points)
    region = p
    hint = None if hint_box is None else as_boxes(hint_box, name="hint_box")[0]
    if hint is not None:
        local = to_box_frame(p, hint)
        keep = ((np.abs(local[:, 0]) <= hint[3] / 2 + margin) & (np.abs(local[:, 1]) <= hint[4] / 2 + margin)
                & (np.abs(local[:, 2]) <= hint[5] / 2 + margin))
        p = p[keep]
    ground_model = _ground_model(region, p, hint, ground)
    if ground_model is not None and p.size:
        p = p[ground_model.height_above(p) >= prm.min_height_above_ground * 0.5]
    if p.shape[0] < 3:
        if hint is None:
            raise InputError("fewer than 3 object points to fit a box to")
        return hint.copy()
    if hint is not None and _faceless(p, hint, prm):
        return _centre_faceless(p, hint, ground_model, prm)
    prior = None
    if hint is not None and prm.use_size_priors:
        prior = SizePrior(hint[3], hint[4], hint[5], hint[3], hint[4])
    elif class_name is None:  # no hint, no class: the points are all there is to the object
        prm = replace(prm, use_size_priors=False)
    fit = fit_cluster(p, ground_model, prm, class_name=class_name, visibility=visibility,
                      prior=prior, yaw_hint=None if hint is None else float(hint[6]))
    return fit.box


@dataclass
class Refit:
    """The UI's re-fit, kept only where it fits better: ``box`` (7,), ``kept`` ("refit" or
    "original"), ``reason`` (why, for the worker), ``refit`` (the re-fitted box, kept or not) and
    the object's points ``total`` with how many the original and the re-fit hold."""

    box: np.ndarray
    kept: str
    reason: str
    refit: np.ndarray
    total: int
    held_original: int
    held_refit: int

    def to_dict(self) -> dict:
        return {"box": [float(v) for v in self.box], "kept": self.kept, "reason": self.reason,
                "refit": [float(v) for v in self.refit],
                "points": {"total": self.total, "original": self.held_original, "refit": self.held_refit}}


def refit_keep_better(points, box, ground=None, class_name: str | None = None,
                      params: OneClickParams | None = None, margin: float = 0.3,
                      visibility: RangeImage | None = None) -> Refit:
    """``fit_box_to_points`` on the user's ``box``, then the better fit of the object's points of
    the re-fit and the box as it was (``sane.oneclick.compare.better_fit``): a re-fit never leaves
    a box fitting its points worse than before."""
    prm = params or OneClickParams()
    original = as_boxes(box, name="box")[0]
    p = _clean_points(points)
    ground_model = _ground_model(p, p[:0], original, ground)  # once, for the fit and the judgement
    fitted = fit_box_to_points(p, original, ground_model, class_name, prm, margin, visibility)
    choice = better_fit(p, original, fitted, ground_model, class_name=class_name, margin=margin,
                        min_height=prm.min_height_above_ground * 0.5)
    kept = "refit" if choice.kept == "after" else "original"
    return Refit(choice.box, kept, choice.reason, np.asarray(fitted, dtype=np.float64).copy(), choice.total,
                 choice.held_before, choice.held_after)


class _PlaneGround(GroundModel):
    """A plane dressed as a GroundModel, so one code path serves both."""

    def __init__(self, plane):
        self.plane = np.asarray(plane, dtype=np.float64)
        super().__init__(np.zeros(2), 1.0, np.zeros((1, 1)), np.zeros((1, 1), bool))

    def height_at(self, xy) -> np.ndarray:
        return plane_height_at(self.plane, np.asarray(xy, dtype=np.float64)[..., :2])
