"""Proposals cut the foreground into the connected clusters of its radius graph in bird's-eye view,
computed on ground-plane squares so that a frame of a million points (several sweeps, merged LiDARs)
costs what its area costs, and the clusters are exactly those of the points' own graph."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import sane.proposals as proposals
from sane.proposals import CLUSTER_RADIUS, foreground_clusters


def _point_graph_clusters(xyz, radius=CLUSTER_RADIUS, min_points=proposals.MIN_CLUSTER_POINTS):
    """The reference: components of the radius graph over the points themselves, ties by first point."""
    n = xyz.shape[0]
    pairs = cKDTree(xyz[:, :2]).query_pairs(radius, output_type="ndarray").reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    out = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)]
    out = [c for c in out if c.size >= min_points]
    out.sort(key=lambda c: (-c.size, c[0]))
    return out


def _blobs(rng, n_blobs=40, gap_band=True):
    """Blobs of very different densities; pairs of them parted by gaps just under and just over the
    radius (where squares' first points lie farther apart than their closest points)."""
    parts = []
    for _ in range(n_blobs):
        centre = rng.uniform(-40, 40, 2)
        count = int(rng.choice([5, 30, 300, 3000]))
        spread = rng.uniform(0.2, 2.0)
        parts.append(np.column_stack([centre + rng.normal(0, spread, (count, 2)), rng.uniform(-1, 1, count)]))
        if gap_band:  # a strip beside it, its nearest point at about the radius from the blob's edge
            edge = parts[-1][:, 0].max()
            gap = CLUSTER_RADIUS + rng.uniform(-0.12, 0.12)
            strip = np.column_stack([np.full(50, edge + gap) + rng.uniform(0, 1.0, 50),
                                     centre[1] + rng.uniform(-1, 1, 50), np.zeros(50)])
            strip[0, :2] = [edge + gap, parts[-1][np.argmax(parts[-1][:, 0]), 1]]
            parts.append(strip)
    xyz = np.concatenate(parts)
    return xyz[rng.permutation(xyz.shape[0])]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_clusters_are_exactly_the_point_graphs(seed):
    xyz = _blobs(np.random.default_rng(seed))
    got = foreground_clusters(xyz)
    want = _point_graph_clusters(xyz)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_coarse_squares_still_give_the_point_graphs_clusters():
    """With squares nearly as wide as the radius most links are decided point by point: the same."""
    xyz = _blobs(np.random.default_rng(5))
    want = _point_graph_clusters(xyz)
    for cell in (0.01, 0.2, 0.3):
        got = foreground_clusters(xyz, cell=cell)
        assert [g.tolist() for g in got] == [w.tolist() for w in want], cell


def test_a_dense_cloud_costs_its_area_not_its_points(monkeypatch):
    """200,000 points on 4 m² (eight sweeps of a car beside the sensor, and more): the radius graph
    over the points would hold some 8e9 pairs; the clustering's tree holds the occupied squares."""
    rng = np.random.default_rng(0)
    car = np.column_stack([rng.uniform(0, 2, 200_000), rng.uniform(0, 2, 200_000), rng.uniform(0, 1.5, 200_000)])
    other = car[:5000] + [5.0, 0.0, 0.0]  # a second object 3 m away
    xyz = np.vstack([car, other])
    sizes = []

    class Counted(cKDTree):
        def __init__(self, data, *args, **kwargs):
            sizes.append(len(data))
            if len(data) > 10_000:
                raise AssertionError(f"a tree over {len(data)} points: the clustering scales with the points")
            super().__init__(data, *args, **kwargs)

    monkeypatch.setattr(proposals, "cKDTree", Counted)
    clusters = foreground_clusters(xyz)
    assert [c.size for c in clusters] == [200_000, 5000]
    assert sizes and max(sizes) <= 2 * (2 / proposals.CLUSTER_CELL + 1) ** 2  # two 2 m squares of cells


def test_no_points_no_clusters():
    assert foreground_clusters(np.zeros((0, 3))) == []
    one = foreground_clusters(np.zeros((20, 3)))
    assert len(one) == 1 and one[0].tolist() == list(range(20))
