"""Drop a fence, wall or hedge standing behind the clicked object from its cluster.

A scanner sees only the faces of an object that face it, and a convex object lies behind each
of them: its other points are on the far side of every face it shows. A straight vertical sheet
with the rest of the cluster between it and the sensor is therefore no face of that object; when
the sheet also runs on in the frame's foreground past the cluster (a fence, a wall, a hedge is
longer than what the growing reached), it is a structure the object was glued to. The interior
of a car seen through its windows is a far line too, but it ends with the car.
"""

from __future__ import annotations

import numpy as np

from sane.oneclick.context import FrameContext

SHEET_TOL = 0.12  # metres: points this close to the line lie on the sheet
SHEET_MIN_POINTS = 8  # fewest sheet points
SHEET_MIN_LENGTH = 1.0  # metres the sheet must show inside the cluster
SHEET_MIN_HEIGHT_SPAN = 0.3  # metres: a vertical sheet, not a scan line on a bonnet
SHEET_BEHIND_SHARE = 0.05  # at most this share of the rest may lie behind the sheet
SHEET_GAP = 0.25  # metres of clear space between the sheet and the rest (its nearest 5 %)
SHEET_CONTINUE = 1.5  # metres past the cluster's ends where the sheet's continuation is sought
SHEET_CONTINUE_TOL = 0.2  # metres from the line a continuation voxel may lie
SHEET_CONTINUE_MIN = 3  # continuation voxels needed
REST_MIN_POINTS = 10  # what is left must still be an object
HYPOTHESIS_POINTS = 40  # points whose pairs propose lines
SCORE_POINTS = 200  # points that score them


def _spread(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, k)).astype(np.int64))


def far_sheet(xyz: np.ndarray, hag: np.ndarray, tol: float = SHEET_TOL) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(sheet mask over ``xyz``, line normal n pointing to the sensor, offset c with n.x = c)
    of the best-supported vertical sheet behind the rest of the points, or None. ``tol``: metres
    from the line a sheet point may lie (a wall is flat, a hedge's leaves are not)."""
    n = xyz.shape[0]
    if n < SHEET_MIN_POINTS + REST_MIN_POINTS:
        return None
    xy = xyz[:, :2]
    # deterministic subsets, spread over the cluster by sorting on the angle around its centre
    order = np.argsort(np.arctan2(*(xy - xy.mean(axis=0)).T[::-1]))
    hyp = xy[order[_spread(n, HYPOTHESIS_POINTS)]]
    sc = xy[order[_spread(n, SCORE_POINTS)]]
    i, j = np.triu_indices(hyp.shape[0], 1)
    d = hyp[j] - hyp[i]
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length >= 0.5
    i, j, d, length = i[ok], j[ok], d[ok], length[ok]
    if i.size == 0:
        return None
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
    c = np.einsum("ij,ij->i", normal, hyp[i])
    flip = c > 0  # orient every normal toward the sensor (origin): n.0 - c > 0
    normal[flip] *= -1.0
    c[flip] *= -1.0
    off = sc @ normal.T - c  # (S, H): > 0 on the sensor's side
    on = np.abs(off) <= tol
    behind = (off < -tol).sum(axis=0)
    rest = (~on).sum(axis=0)
    valid = (behind <= SHEET_BEHIND_SHARE * np.maximum(rest, 1)) & (rest >= 0.3 * sc.shape[0])
    support = np.where(valid, on.sum(axis=0), -1)
    best = int(np.argmax(support))
    if support[best] < 3:
        return None
    nrm, off_c = normal[best], float(c[best])
    full = xy @ nrm - off_c
    mask = np.abs(full) <= tol
    rest_off = full[~mask]
    if (mask.sum() < SHEET_MIN_POINTS or (~mask).sum() < REST_MIN_POINTS
            or (rest_off < -tol).mean() > SHEET_BEHIND_SHARE
            or np.percentile(rest_off, 5) < SHEET_GAP + tol):
        return None
    along = xy[mask] @ np.array([-nrm[1], nrm[0]])
    if np.ptp(along) < SHEET_MIN_LENGTH or np.ptp(hag[mask]) < SHEET_MIN_HEIGHT_SPAN:
        return None
    return mask, nrm, off_c


def _continues(ctx: FrameContext, xy_sheet: np.ndarray, nrm: np.ndarray, c: float,
               z: float) -> bool:
    """Whether the frame's foreground carries the sheet on past either end of the cluster's."""
    t = np.array([-nrm[1], nrm[0]])
    along = xy_sheet @ t
    for end, sign in ((along.max(), 1.0), (along.min(), -1.0)):
        centre = nrm * c + t * (end + sign * SHEET_CONTINUE / 2.0)
        q = ctx.to_grow([centre[0], centre[1], z])
        vox = np.asarray(ctx.tree.query_ball_point(q, SHEET_CONTINUE / 2.0 + 2.0), dtype=np.int64)
        if vox.size == 0:
            continue
        p = ctx.vox_centres[vox, :2]
        a = (p @ t - end) * sign
        near = (np.abs(p @ nrm - c) <= SHEET_CONTINUE_TOL) & (a > 0.2) & (a <= SHEET_CONTINUE)
        if np.count_nonzero(near) >= SHEET_CONTINUE_MIN:
            return True
    return False


def drop_far_sheet(ctx: FrameContext, fg_pts: np.ndarray, rough_tol: float = 0.0,
                   tall_above: float = 0.0) -> tuple[np.ndarray, tuple | None]:
    """(``fg_pts`` (indices into ``ctx.fg_xyz``) without a structure standing behind the object,
    the dropped sheet's line (n, c, tol): n.x = c on it, or None when nothing was dropped).

    ``rough_tol`` (``OneClickParams.sheet_rough_tol``): a second, looser sheet tolerance (m) for a
    hedge, tried when no flat sheet is found; ``tall_above`` (``OneClickParams.sheet_tall_above``):
    a sheet whose top stands this far (m) above the top of the rest is dropped even where the
    frame does not carry it on (0: never)."""
    if ctx.tree is None or fg_pts.size < SHEET_MIN_POINTS + REST_MIN_POINTS:
        return fg_pts, None
    xyz = ctx.fg_xyz[fg_pts]
    hag = ctx.ground.height_above(xyz)
    for tol in (SHEET_TOL, rough_tol) if rough_tol > SHEET_TOL else (SHEET_TOL,):
        found = far_sheet(xyz, hag, tol)
        if found is None:
            continue
        mask, nrm, c = found
        tall = tall_above > 0 and hag[mask].max() >= hag[~mask].max() + tall_above
        if tall or _continues(ctx, xyz[mask, :2], nrm, c, float(xyz[mask, 2].mean())):
            return fg_pts[~mask], (nrm, c, tol)
    return fg_pts, None
