"""Clustering around a click: region growing by radius search (SAnE) and a local DBSCAN.

Region growing is a breadth-first search on the foreground voxel graph: each round asks the KD-tree
for the neighbours of the newest voxels only, so the cost is that of the object, not of the frame
(Latte's whole-frame DBSCAN took seconds). The radius grows with range because a far object's scan
lines lie further apart.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def growth_radius(ranges: np.ndarray, radius: float, per_metre: float, max_radius: float) -> np.ndarray:
    """Per-voxel radius max(radius, per_metre * range), capped at max_radius."""
    return np.minimum(np.maximum(radius, per_metre * np.asarray(ranges, dtype=np.float64)),
                      max(max_radius, radius))


def _flatten(lists) -> np.ndarray:
    return np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64)


def grow_components(tree: cKDTree, centres: np.ndarray, radii: np.ndarray, seeds: np.ndarray,
                    allowed: np.ndarray | None = None, click_xy=None,
                    max_extent: float = np.inf, max_size: int | None = None) -> list[np.ndarray]:
    """Connected components (voxel indices) reached from ``seeds``.

    A voxel joins when it lies within the radius of a member (the member's radius), is
    ``allowed`` (when a mask is given) and lies within ``max_extent`` of ``click_xy`` in
    bird's-eye view. Each seed not yet reached starts a new component. A component stops
    growing once it holds ``max_size`` voxels (a facade is no object; it need not be walked).
    """
    n = centres.shape[0]
    label = np.full(n, -1, dtype=np.int64)
    comps: list[np.ndarray] = []
    cxy = None if click_xy is None else np.asarray(click_xy, dtype=np.float64)[:2]
    for s in np.asarray(seeds, dtype=np.int64):
        if label[s] >= 0:
            continue
        k = len(comps)
        label[s] = k
        members = [np.array([s])]
        frontier = np.array([s])
        size = 1
        while frontier.size:
            nb = tree.query_ball_point(centres[frontier], radii[frontier], return_sorted=False)
            cand = np.unique(_flatten(nb))
            cand = cand[label[cand] < 0]
            if allowed is not None:
                cand = cand[allowed[cand]]
            if cxy is not None and np.isfinite(max_extent) and cand.size:
                d2 = ((centres[cand, :2] - cxy) ** 2).sum(axis=1)
                cand = cand[d2 <= max_extent**2]
            label[cand] = k
            members.append(cand)
            frontier = cand
            size += cand.size
            if max_size is not None and size >= max_size:
                break
        comps.append(np.concatenate(members))
    return comps


def split_components(xyz: np.ndarray, radius: float) -> np.ndarray:
    """Component label of each of (n, 3) points linked at ``radius``: one pass over all pairs,
    cheaper than a breadth-first search when a large cluster is cut again and again."""
    n = xyz.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(xyz).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def dbscan_components(xy: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """DBSCAN labels (-1 noise) of (n, d) points, with scipy only.

    Core points have at least ``min_samples`` neighbours within ``eps`` (themselves included);
    cores within ``eps`` of each other share a cluster; a border point joins its nearest core.
    """
    n = xy.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return labels
    tree = cKDTree(xy)
    counts = tree.query_ball_point(xy, eps, return_length=True)
    core = np.flatnonzero(counts >= min_samples)
    if core.size == 0:
        return labels
    core_tree = cKDTree(xy[core])
    pairs = core_tree.query_pairs(eps, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(core.size, core.size))
    _, comp = connected_components(graph, directed=False)
    labels[core] = comp
    rest = np.flatnonzero(labels < 0)
    if rest.size:
        d, j = core_tree.query(xy[rest], distance_upper_bound=eps)
        ok = np.isfinite(d)
        labels[rest[ok]] = comp[j[ok]]
    return labels
