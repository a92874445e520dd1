"""Greedy search (the paper's Algorithm 2): slide a box over a grid to where it holds most points.

Around the current centre, a (2n+1) x (2n+1) grid of offsets (along and across the box heading,
optionally at a few yaw offsets) is scored by the number of non-ground points inside each
candidate; ties are broken by the smallest mean point-to-nearest-edge distance in bird's-eye view
(the object's visible faces then sit on the box's edges). The grid is re-centred on the winner and
searched again while the count improves (or, at equal count, the edge distance clearly improves).

Everything per level is vectorised over a local crop of the points: with the grid laid out in the
box's own axes, "inside along l" and "inside along w" are separable, so all counts are one matrix
product (candidates_l, N) @ (N, candidates_w). The only Python loops run over recursion levels and
yaw offsets.

The visited centres are returned as the search path, which backtracking walks back along.

A box must not reach toward the sensor past the object's visible face: the beams that met the face
passed through that space. Every candidate's *front gap* is how far, at the least, the box goes on
in front of its points along their lines of sight (0 when the nearest face lies on the box's
edge). Among the best counts, a front gap beyond ``front_gap_tolerance`` counts against a
candidate, and the search moves on at an equal count when the excess shrinks: a car carried back
from one box, whose prior puts it toward the sensor, has no points beyond its visible face that a
count could pull it back with.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import wrap_yaw
from sane.freespace import front_gaps
from sane.tracking.params import TrackingParams
from sane.tracking.pointgrid import PointGrid


@dataclass
class SearchResult:
    box: np.ndarray  # (7,) the chosen box
    path: np.ndarray  # (P, 7) boxes visited, path[0] is the start, path[-1] is ``box``
    count: int  # points inside the chosen box (non-ground)
    mean_edge_dist: float  # mean point-to-edge distance of those points (m)
    fell_back: bool  # True when too few points: the start box was kept
    floor: float = -np.inf  # ground height used (points below it were ignored)
    # the crop searched last (non-ground points within ``crop_half`` of ``crop_centre``), so a
    # refinement nearby can reuse it instead of cropping the frame again
    crop_points: np.ndarray | None = None
    crop_centre: np.ndarray | None = None
    crop_half: float = 0.0
    # (2,) how far (std, m, along and across the box) the chosen place could move and hold about as
    # many points: the candidates of the last level within a count's own noise of the best
    # (``plateau_spread``); what the points pin down, and what they leave open
    spread: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def covers(self, box: np.ndarray, padding: float) -> bool:
        """Whether a search of ``box`` with ``padding`` stays inside the stored crop."""
        if self.crop_points is None:
            return False
        need = 0.5 * float(np.hypot(box[3], box[4])) + padding * np.sqrt(2.0) + max(padding, 0.5)
        off = float(np.max(np.abs(np.asarray(box[:2]) - self.crop_centre)))
        return off + need <= self.crop_half


def ground_floor(xyz: np.ndarray, box: np.ndarray, params: TrackingParams) -> float:
    """Height under which points count as ground for this box.

    The box bottom + ``ground_margin``; with ``local_ground`` the bottom is raised to the local
    ground (a low percentile of the heights near the box bottom) when the box sinks below it.
    """
    bottom = float(box[2] - box[5] / 2.0)
    if params.local_ground and xyz.shape[0]:
        z = xyz[:, 2]
        near = z[(z > bottom - 1.0) & (z < bottom + 0.6)]
        if near.size >= 10:
            k = near.size // 10  # the 10th percentile, without a full sort
            bottom = max(bottom, float(np.partition(near, k)[k]))
    return bottom + params.ground_margin


def _grid(padding: float, stride: float, max_steps: int) -> np.ndarray:
    n = int(max(0, min(round(padding / max(stride, 1e-6)), max_steps)))
    if n == 0:
        return np.zeros(1)
    return np.linspace(-padding, padding, 2 * n + 1)


def _evaluate(pts: np.ndarray, box: np.ndarray, offsets: np.ndarray, yaws, gap_tol: float = np.inf):
    """Best candidate around ``box`` among offsets x offsets x yaws.

    Returns (count, front-gap excess, mean edge distance, new box) of the best candidate and the
    centre's own (count, front-gap excess, mean edge distance). The excess is 0 when
    ``gap_tol`` is infinite.
    """
    hl, hw = box[3] / 2.0, box[4] / 2.0
    k = offsets.size
    centre_idx = k // 2
    best = (-1, np.inf, np.inf, box)
    here = (0, np.inf, np.inf)
    spread = np.zeros(2)
    for dyaw in yaws:
        yaw = box[6] + dyaw
        c, s = np.cos(yaw), np.sin(yaw)
        dx, dy = pts[:, 0] - box[0], pts[:, 1] - box[1]
        qx, qy = dx * c + dy * s, -dx * s + dy * c  # points in the candidate's axes
        lx = np.abs(qx[None, :] - offsets[:, None])  # (k, N): |along-l coordinate| per offset
        ly = np.abs(qy[None, :] - offsets[:, None])
        inx, iny = lx <= hl, ly <= hw
        counts = inx.astype(np.float32) @ iny.astype(np.float32).T  # (k, k): [offset_l, offset_w]
        cmax = counts.max() if counts.size else 0.0
        if dyaw == 0.0:
            spread = plateau_spread(counts, offsets)
        tied = np.argwhere(counts >= cmax - 0.5) if cmax > 0 else np.zeros((0, 2), dtype=int)
        if dyaw == 0.0:
            tied = np.vstack([tied, [[centre_idx, centre_idx]]])  # always score the centre
        ii, jj = tied[:, 0], tied[:, 1]
        inside = inx[ii] & iny[jj]  # (T, N)
        edge = np.minimum(hl - lx[ii], hw - ly[jj])
        n_in = inside.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            dist = np.where(n_in > 0, (edge * inside).sum(axis=1) / np.maximum(n_in, 1), np.inf)
        if np.isfinite(gap_tol) and ii.size:
            gap = front_gaps(qx[None, :] - offsets[ii][:, None], qy[None, :] - offsets[jj][:, None],
                             hl, hw, c, s, pts, inside)
            excess = np.round(np.maximum(np.where(np.isfinite(gap), gap, 0.0) - gap_tol, 0.0), 2)
        else:
            excess = np.zeros(ii.size)
        if dyaw == 0.0:
            here = (int(n_in[-1]), float(excess[-1]), float(dist[-1]))
            ii, jj, n_in, dist, excess = ii[:-1], jj[:-1], n_in[:-1], dist[:-1], excess[:-1]
        if ii.size == 0:
            continue
        # among the maximal counts, the smallest front-gap excess, then the smallest edge distance
        cand = np.flatnonzero(n_in == n_in.max())
        cand = cand[excess[cand] == excess[cand].min()]
        pick = cand[np.argmin(dist[cand])]
        cnt, exc, dst = int(n_in[pick]), float(excess[pick]), float(dist[pick])
        if (cnt, -exc, -dst) > (best[0], -best[1], -best[2]):
            u, v = offsets[ii[pick]], offsets[jj[pick]]
            nb = box.copy()
            nb[0] += u * c - v * s
            nb[1] += u * s + v * c
            nb[6] = wrap_yaw(yaw)
            best = (cnt, exc, dst, nb)
    return best, here, spread


PLATEAU_LOSS = 4  # points a place may lose against the best and still be as good (see plateau_spread)


def plateau_spread(counts: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(2,) std (m) along and across of the grid offsets whose count lies within ``PLATEAU_LOSS``
    of the best. Two places differ only by the points one holds and the other does not; a place
    that loses n of them against the best (and gains none) is worse beyond two standard deviations
    of a fair split only when n > 2 sqrt(n), n > 4. A box whose faces the points pin has a narrow
    plateau; a far, sparse or end-on one slides along it."""
    cmax = float(counts.max()) if counts.size else 0.0
    if cmax <= 0:
        return np.full(2, float(np.std(offsets)))
    ii, jj = np.nonzero(counts >= cmax - PLATEAU_LOSS)
    return np.array([float(np.std(offsets[ii])), float(np.std(offsets[jj]))])


def greedy_search(
    xyz: np.ndarray,
    box,
    params: TrackingParams | None = None,
    *,
    padding: float | None = None,
    stride: float | None = None,
    floor: float | None = None,
    dist_tolerance: float | None = None,
) -> SearchResult:
    """Algorithm 2 for one box over the points ``xyz`` (N, >=3) of the frame it is searched in
    (or a ``PointGrid`` of them).

    ``padding``/``stride`` default to the params' search values (refinement passes smaller ones).
    ``floor``: ground height to ignore points below (computed from the crop when None).
    ``dist_tolerance`` overrides the params' one.
    """
    params = params or TrackingParams()
    start = np.asarray(box, dtype=np.float64).reshape(7).copy()
    pad = params.padding if padding is None else float(padding)
    tol = params.dist_tolerance if dist_tolerance is None else float(dist_tolerance)
    step = params.stride if stride is None else float(stride)
    offsets = _grid(pad, step, params.max_steps_per_axis)
    yaws = (0.0,) + tuple(float(y) for y in params.yaw_offsets if y != 0.0)
    half_diag = 0.5 * float(np.hypot(start[3], start[4]))
    reach = half_diag + pad * np.sqrt(2.0)
    margin = max(pad, 0.5)
    top = start[2] + start[5] / 2.0
    grid = xyz if isinstance(xyz, PointGrid) else PointGrid(xyz, use_grid=False)
    near = grid.crop(start, reach + margin, start[2] - start[5] / 2.0 - 1.0, top)
    if floor is None:
        floor = ground_floor(near, start, params)
    crop_centre = start[:2].copy()
    pts = near[near[:, 2] >= floor]

    current = start
    path = [start.copy()]
    count, excess, dist = -1, np.inf, np.inf
    spread = np.zeros(2)
    gap_tol = params.front_gap_tolerance
    for _ in range(max(int(params.max_depth), 1)):
        if np.max(np.abs(current[:2] - crop_centre)) > margin:  # drifted off the crop: re-crop
            crop_centre = current[:2].copy()
            pts = grid.crop(current, reach + margin, floor, top)
        (cnt, exc, dst, nb), here, spread = _evaluate(pts, current, offsets, yaws, gap_tol)
        if count < 0:
            count, excess, dist = here
        better = cnt > count or (cnt == count and (exc < excess or (exc == excess and dst < dist - tol)))
        if not better:
            break
        count, excess, dist, current = cnt, exc, dst, nb
        path.append(nb.copy())
    kept = dict(floor=floor, crop_points=pts, crop_centre=crop_centre, crop_half=reach + margin, spread=spread)
    if count < params.min_points:
        return SearchResult(start, start[None, :].copy(), max(count, 0), dist, True, **kept)
    return SearchResult(current, np.array(path), count, dist, False, **kept)
