"""The UI's "re-fit" and "estimate height" on a box the user placed or moved: the user's box is
the evidence here (its points, its heading, its size), and there may be no frame context at all,
so the ground comes from a local RANSAC plane when none is given."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sane.boxes import as_boxes, to_box_frame
from sane.errors import InputError
from sane.ground import GroundModel, fit_plane_ransac, plane_height_at
from sane.oneclick.context import RangeImage
from sane.oneclick.fit import fit_cluster, ground_under
from sane.oneclick.params import OneClickParams, SizePrior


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


def fit_box_to_points(points, hint_box=None, ground=None, class_name: str | None = None,
                      params: OneClickParams | None = None, margin: float = 0.3,
                      visibility: RangeImage | None = None) -> np.ndarray:
    """Re-fit a box to the points it holds (the UI's "re-fit" on a box the user moved).

    With ``hint_box`` the points inside it (grown by ``margin``) are used, its heading picks which
    fitted axis is the length, and its size is the prior a partly seen object grows to. Without
    one, every given point is the object. ``ground`` as in ``estimate_height``. Returns (7,).
    """
    prm = params or OneClickParams()
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    p = p[np.all(np.isfinite(p[:, :3]), axis=1), :3]
    hint = None if hint_box is None else as_boxes(hint_box, name="hint_box")[0]
    if hint is not None:
        local = to_box_frame(p, hint)
        keep = ((np.abs(local[:, 0]) <= hint[3] / 2 + margin) & (np.abs(local[:, 1]) <= hint[4] / 2 + margin)
                & (np.abs(local[:, 2]) <= hint[5] / 2 + margin))
        region = p
        p = p[keep]
    else:
        region = p
    if ground is None:
        ref = hint if hint is not None else (np.r_[p.mean(axis=0), 1, 1, 1, 0] if p.size else None)
        plane = _ransac_ground_near(region, ref) if ref is not None else None
        if plane is not None:
            ground_model = _PlaneGround(plane)
        elif hint is not None:
            ground_model = _PlaneGround(np.array([0, 0, 1.0, -(hint[2] - hint[5] / 2)]))
        elif p.size:
            ground_model = _PlaneGround(np.array([0, 0, 1.0, -p[:, 2].min()]))
        else:
            ground_model = None
    elif isinstance(ground, GroundModel):
        ground_model = ground
    else:
        g = np.asarray(ground, dtype=np.float64)
        ground_model = _PlaneGround(g if g.shape == (4,) else np.array([0, 0, 1.0, -float(g)]))
    if ground_model is not None and p.size:
        p = p[ground_model.height_above(p) >= prm.min_height_above_ground * 0.5]
    if p.shape[0] < 3:
        if hint is None:
            raise InputError("fewer than 3 object points to fit a box to")
        return hint.copy()
    prior = None
    if hint is not None and prm.use_size_priors:
        prior = SizePrior(hint[3], hint[4], hint[5], hint[3], hint[4])
    elif class_name is None:  # no hint, no class: the points are all there is to the object
        prm = replace(prm, use_size_priors=False)
    fit = fit_cluster(p, ground_model, prm, class_name=class_name, visibility=visibility,
                      prior=prior, yaw_hint=None if hint is None else float(hint[6]))
    return fit.box


class _PlaneGround(GroundModel):
    """A plane dressed as a GroundModel, so one code path serves both."""

    def __init__(self, plane):
        self.plane = np.asarray(plane, dtype=np.float64)
        super().__init__(np.zeros(2), 1.0, np.zeros((1, 1)), np.zeros((1, 1), bool))

    def height_at(self, xy) -> np.ndarray:
        return plane_height_at(self.plane, np.asarray(xy, dtype=np.float64)[..., :2])
