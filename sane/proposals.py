"""Automatic proposals: boxes for every object of a frame, and their linking into tracks.

``propose_frame`` is what the precompute job runs per frame: segment, cut the foreground into
connected clusters, and run the one-click fit on each cluster as if the annotator had clicked it,
so proposals and one-click boxes are the same boxes. Each proposal is then scored by a learned
segmenter: the share of its points that the network calls an object. The geometric segmenter finds
every object but also every wall and bush (it measures best for one-click, which needs recall);
the learned one tells them apart (``python -m sane.bench proposals``: held-out average precision in
the README), so the tool shows the proposals that are likely objects. ``link_tracks`` associates the proposals of
consecutive frames (Hungarian assignment on predicted centre distance, in the world frame when
poses exist) and fills short gaps by interpolation, so workers start from tracks, not frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from sane.boxes import transform_boxes, wrap_yaw
from sane.iou import bev_iou_matrix
from sane.oneclick import SIZE_PRIORS, build_context, one_click
from sane.segmentation import BACKGROUND, get_segmenter
from sane.segmentation import default_segmenter_name as best_segmenter_name
from sane.segmentation.base import segmenter_version
from sane.tracking.motion import MotionModel

PROPOSER_VERSION = "3"
CLUSTER_RADIUS = 0.5  # metres: foreground points closer than this belong to one cluster
CLUSTER_CELL = 0.05  # metres: points in one square this wide are one node of the cluster graph
MIN_CLUSTER_POINTS = 15
MAX_PROPOSALS = 200
MAX_CLUSTER_EXTENT = 25.0  # metres: a foreground cluster wider than any vehicle is a building or hedge
HEIGHT_SLACK = (0.45, 1.6)  # a proposal's height must lie within these factors of its class's height
DUPLICATE_IOU = 0.5  # BEV IoU above which a proposal repeats an earlier one
# The learned segmenter that scores proposals, and the score below which the tool hides one: chosen
# with ``python -m sane.bench proposals`` on models that never saw the folder they were scored on.
DEFAULT_SCORER = "ce"
MIN_SHOWN_SCORE = 0.5
NO_SCORER = "none"


def plausible(box: np.ndarray, class_name: str | None, observed_extent=None) -> bool:
    """Whether a fitted box could be an object of its class: walls, hedges and kerbs are not."""
    prior = SIZE_PRIORS.get(class_name or "")
    if prior is None:
        return False
    length, width, height = (float(v) for v in box[3:6])
    if length > prior.max_length or width > prior.max_width:
        return False
    if not HEIGHT_SLACK[0] * prior.height <= height <= HEIGHT_SLACK[1] * prior.height:
        return False
    if observed_extent is not None and max(observed_extent) > prior.max_length:
        return False
    return True


@dataclass
class FrameProposals:
    boxes: np.ndarray  # (K, 7)
    classes: list[str]
    scores: np.ndarray  # (K,)
    point_counts: np.ndarray  # (K,)
    class_ids: np.ndarray  # (N,) int8 per-point segmentation of the frame
    model_name: str = ""
    scorer_name: str = ""  # what gave the scores ("" when they are the geometric confidence)
    members: list = field(default_factory=list)  # per proposal, the indices of its points


def default_segmenter_name() -> str:
    """The segmenter that measured best for one-click (see README, segmentation benchmark)."""
    return best_segmenter_name()


@lru_cache(maxsize=4)
def get_scorer(name: str = DEFAULT_SCORER):
    """The learned segmenter that scores proposals (built once per process), or None for "none"."""
    if name == NO_SCORER:
        return None
    return get_segmenter(name)


def proposer_version(scorer_name: str = DEFAULT_SCORER) -> str:
    seg = get_segmenter(default_segmenter_name())
    version = f"{seg.name}-{seg.version}+proposals-{PROPOSER_VERSION}"
    return version if scorer_name == NO_SCORER else f"{version}+{segmenter_version(scorer_name)}"


def objectness(scorer_result, indices: np.ndarray) -> float:
    """Share of a proposal's points the scorer calls an object (any foreground class)."""
    return float(np.mean(scorer_result.class_ids[indices] != BACKGROUND)) if len(indices) else 0.0


def foreground_clusters(xyz: np.ndarray, radius: float = CLUSTER_RADIUS, min_points: int = MIN_CLUSTER_POINTS,
                        cell: float = CLUSTER_CELL):
    """Connected components of the radius graph of the points in bird's-eye view (two points closer
    than ``radius`` are linked); lists of point indices (ascending), largest first.

    Computed on the occupied ``cell``-sized squares of the ground plane, not on the point pairs: a
    radius graph over a million points (several sweeps, merged LiDARs) holds some 400 million pairs
    (6 GB), while the squares cost what the area they cover costs. The points of a square lie within
    its diagonal of each other, less than ``radius``: one node. Two squares whose first points lie
    within ``radius`` are linked; two whose first points lie within ``radius`` plus two diagonals
    and that are not joined already are linked when any point of one lies within ``radius`` of any
    of the other (``_close_pairs``). So the components are exactly the points' own.
    """
    n = xyz.shape[0]
    if n == 0:
        return []
    xy = np.asarray(xyz[:, :2], dtype=np.float64)
    keys = np.floor(xy / cell).astype(np.int64)
    keys -= keys.min(axis=0)
    flat = keys[:, 0] * (int(keys[:, 1].max()) + 1) + keys[:, 1]
    _, first, node = np.unique(flat, return_index=True, return_inverse=True)
    node = node.reshape(-1)
    m = first.shape[0]
    reach = radius + 2.0 * np.sqrt(2.0) * cell
    pairs = cKDTree(xy[first]).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
    gap = np.hypot(*(xy[first[pairs[:, 0]]] - xy[first[pairs[:, 1]]]).T)
    near, band = pairs[gap <= radius], pairs[gap > radius]
    _, labels = connected_components(_graph(near, m), directed=False)
    band = band[labels[band[:, 0]] != labels[band[:, 1]]]
    if band.shape[0]:  # squares not joined yet whose points may still lie within radius
        order = np.argsort(node, kind="stable")
        start = np.concatenate([[0], np.cumsum(np.bincount(node, minlength=m))])
        linked = _close_pairs(xy, order, start, band, radius)
        near = np.vstack([near, band[linked]])
        _, labels = connected_components(_graph(near, m), directed=False)
    point_labels = labels[node]
    sizes = np.bincount(point_labels)
    order = np.argsort(point_labels, kind="stable")
    splits = np.split(order, np.cumsum(sizes)[:-1])
    keep = [s for s in splits if s.size >= min_points]
    keep.sort(key=lambda s: (-s.size, s[0]))  # ties by their first point, as a graph over the points numbers them
    return keep


def _graph(pairs: np.ndarray, m: int):
    return coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))


def _close_pairs(xy, order, start, pairs, radius: float, chunk: int = 1 << 21) -> np.ndarray:
    """(P,) whether any point of square a lies within ``radius`` of any point of square b, for each
    pair (a, b) of ``pairs``; the squares' points are ``order[start[s]:start[s + 1]]``. Every
    point pair of the two squares is tested, in chunks of about ``chunk`` point pairs."""
    size = np.diff(start)
    work = size[pairs[:, 0]] * size[pairs[:, 1]]
    ends = np.cumsum(work)
    out = np.zeros(pairs.shape[0], dtype=bool)
    lo = 0
    while lo < pairs.shape[0]:
        hi = max(lo + 1, int(np.searchsorted(ends, ends[lo] - work[lo] + chunk, side="right")))
        p, w = pairs[lo:hi], work[lo:hi]
        a, b = p[:, 0], p[:, 1]
        owner = np.repeat(np.arange(p.shape[0]), w)  # the pair each point pair belongs to
        k = np.arange(int(w.sum())) - np.repeat(np.cumsum(w) - w, w)  # its rank within the pair
        sb = size[b][owner]
        ia = order[start[a][owner] + k // sb]
        ib = order[start[b][owner] + k % sb]
        close = ((xy[ia] - xy[ib]) ** 2).sum(axis=1) <= radius * radius
        out[lo:hi] = np.bincount(owner[close], minlength=p.shape[0]) > 0
        lo = hi
    return out


def propose_frame(points: np.ndarray, segmenter=None, params=None, scorer=None, sensor=None) -> FrameProposals:
    """Boxes for every foreground cluster of a frame (the one-click fit at each cluster's centre).

    ``scorer``: a segmenter whose foreground scores each proposal (``objectness``); None keeps the
    geometric segmenter's mean confidence as the score. ``sensor``: the scene's ``SensorProfile``
    (None: read from the frame), as for ``build_context``.
    """
    seg = segmenter or get_segmenter(default_segmenter_name())
    ctx = build_context(points, seg, params, sensor=sensor)
    scored = scorer.segment(points) if scorer is not None else None
    fg = np.flatnonzero(ctx.segmentation.foreground)
    claimed = np.zeros(points.shape[0], dtype=bool)
    boxes, classes, scores, counts, members = [], [], [], [], []
    for cluster in foreground_clusters(points[fg, :3]):
        idx = fg[cluster]
        idx = idx[~claimed[idx]]
        if idx.size < MIN_CLUSTER_POINTS:
            continue
        xy = points[idx, :2]
        if np.max(xy.max(axis=0) - xy.min(axis=0)) > MAX_CLUSTER_EXTENT:
            continue
        click = points[idx[np.argmin(((xy - xy.mean(axis=0)) ** 2).sum(axis=1))], :3]
        result = one_click(ctx, click, params)
        claimed[idx] = True
        if not result.ok:
            continue
        claimed[result.indices] = True
        if not plausible(result.box, result.class_name, result.diagnostics.get("observed_extent")):
            continue
        if boxes and bev_iou_matrix(result.box[None], np.array(boxes)).max() > DUPLICATE_IOU:
            continue  # a second cluster of an object already proposed (a car's far side, a mirror)
        boxes.append(result.box)
        classes.append(result.class_name or "Car")
        counts.append(len(result.indices))
        members.append(np.asarray(result.indices, dtype=np.int64))
        if scored is not None:
            scores.append(objectness(scored, result.indices))
        else:
            conf = ctx.segmentation.confidence[result.indices]
            scores.append(float(np.clip(conf.mean() if conf.size else 0.5, 0, 1)))
        if len(boxes) >= MAX_PROPOSALS:
            break
    return FrameProposals(
        np.array(boxes, dtype=np.float64).reshape(-1, 7), classes, np.array(scores), np.array(counts, dtype=np.int64),
        ctx.segmentation.class_ids.astype(np.int8), model_name=f"{seg.name}-{seg.version}",
        scorer_name="" if scorer is None else f"{scorer.name}-{scorer.version}", members=members,
    )


@dataclass
class LinkedTracks:
    track_ids: list[np.ndarray]  # per frame, the track of each input box
    filled: list[list[tuple]] = field(default_factory=list)  # per frame: (track, box, class, score) added
    n_tracks: int = 0


def link_tracks(boxes_per_frame, classes_per_frame, poses=None, timestamps=None, gate: float = 2.5,
                max_gap: int = 2, scores_per_frame=None) -> LinkedTracks:
    """Associate boxes of consecutive frames into tracks; interpolate gaps of up to ``max_gap`` frames.

    A box filling a gap scores the lower of its two ends (``scores_per_frame``; 0.5 without them).
    """
    n_frames = len(boxes_per_frame)
    if scores_per_frame is None:
        scores_per_frame = [np.full(len(np.asarray(b).reshape(-1, 7)), 0.5) for b in boxes_per_frame]
    times = np.asarray(timestamps if timestamps is not None else np.arange(n_frames) * 0.1, dtype=np.float64)
    world = [transform_boxes(b, poses[i]) if poses is not None else np.asarray(b, dtype=np.float64).reshape(-1, 7)
             for i, b in enumerate(boxes_per_frame)]
    track_ids = [np.full(len(b), -1, dtype=np.int64) for b in world]
    # live tracks: id -> (last frame, Kalman motion model, class); the tracker's own filter predicts
    live: dict[int, tuple[int, MotionModel, str]] = {}
    history: dict[int, list[tuple[int, np.ndarray, str, float]]] = {}
    next_id = 0
    for t in range(n_frames):
        cur = world[t]
        ids = [k for k, v in live.items() if t - v[0] <= max_gap + 1]
        if ids and len(cur):
            pred = np.array([live[k][1].predict(times[t])[0][:2] for k in ids])
            cost = np.linalg.norm(pred[:, None, :] - cur[None, :, :2], axis=2)
            same_class = np.array([[live[k][2] == c for c in classes_per_frame[t]] for k in ids])
            cost = cost + np.where(same_class, 0.0, 1.0)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols):
                if cost[r, c] <= gate:
                    track_ids[t][c] = ids[r]
        for c in range(len(cur)):
            key = int(track_ids[t][c])
            if key < 0:
                key = next_id
                next_id += 1
                track_ids[t][c] = key
                model = MotionModel()
                model.initiate(cur[c], times[t])
            else:
                model = live[key][1]
                model.update(cur[c], times[t])
            live[key] = (t, model, classes_per_frame[t][c])
            history.setdefault(key, []).append(
                (t, cur[c].copy(), classes_per_frame[t][c], float(scores_per_frame[t][c])))
    filled: list[list[tuple]] = [[] for _ in range(n_frames)]
    for key, items in history.items():
        for (t0, b0, cls, s0), (t1, b1, _, s1) in zip(items, items[1:]):
            for t in range(t0 + 1, t1):
                a = (times[t] - times[t0]) / max(times[t1] - times[t0], 1e-9)
                box = b0 + a * (b1 - b0)
                box[6] = wrap_yaw(b0[6] + a * wrap_yaw(b1[6] - b0[6]))
                if poses is not None:
                    box = transform_boxes(box, np.linalg.inv(poses[t]))[0]
                filled[t].append((key, box, cls, min(s0, s1)))
    return LinkedTracks(track_ids, filled, next_id)
