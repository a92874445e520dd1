"""Grouping boxes of several workers into objects, since nothing says which worker is right.

Every pair of workers is matched frame by frame; matched pairs are merged greedily, best IoU
first, never putting two boxes of one worker in one cluster. Greedy on all pairs (not worker after
worker) makes the result independent of the order workers are listed in, so an outlier listed
first cannot split everybody else's cluster. Clusters of different frames are then linked into
consensus tracks by the workers' own track ids, the links most workers agree on first; a track keeps
the id its workers gave it where they agree. A cluster is in the result when the workers who drew it
hold more than ``min_agreement`` of the task's trust (a share of heads when nobody has any trust).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sane.iou import bev_iou_paired
from sane.qa.consensus import consensus_box
from sane.qa.matching import match_boxes
from sane.qa.records import Cluster, sort_key

MIN_WEIGHT = 1e-6  # a zero-trust worker still counts in agreement, not in the consensus shape


class _Groups:
    """Union-find whose groups carry a set of labels that must stay disjoint (cannot-link)."""

    def __init__(self, labels: Sequence):
        self.parent = list(range(len(labels)))
        self.labels = [{lab} for lab in labels]

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, i: int, j: int) -> bool:
        ri, rj = self.find(i), self.find(j)
        if ri == rj or self.labels[ri] & self.labels[rj]:
            return False
        if len(self.labels[ri]) < len(self.labels[rj]):
            ri, rj = rj, ri
        self.parent[rj] = ri
        self.labels[ri] |= self.labels[rj]
        self.labels[rj] = set()
        return True

    def groups(self) -> list[list[int]]:
        out: dict = {}
        for i in range(len(self.parent)):
            out.setdefault(self.find(i), []).append(i)
        return list(out.values())


def _vote(classes: Sequence[str], weights: np.ndarray) -> str:
    tally: dict = {}
    for c, w in zip(classes, weights):
        tally[c] = tally.get(c, 0.0) + float(w)
    return max(sorted(tally), key=lambda c: tally[c])


def cluster_frame(frame, workers, anns, trust, params) -> list[Cluster]:
    """Clusters of one frame from the pairwise matches of every pair of workers."""
    nodes = [(w, i) for w in workers for i in anns[w].get(frame, [])]
    if not nodes:
        return []
    index = {node: n for n, node in enumerate(nodes)}
    edges = []
    for a_pos, wa in enumerate(workers):
        ia = anns[wa].get(frame, [])
        if not ia:
            continue
        ba = np.array([anns[wa]["items"][i].box for i in ia])
        for wb in workers[a_pos + 1:]:
            ib = anns[wb].get(frame, [])
            if not ib:
                continue
            bb = np.array([anns[wb]["items"][i].box for i in ib])
            m = match_boxes(ba, bb, params.match_iou)
            edges.extend((float(v), index[(wa, ia[r])], index[(wb, ib[c])]) for r, c, v in zip(m.rows, m.cols, m.ious))
    groups = _Groups([w for w, _ in nodes])
    for _, i, j in sorted(edges, key=lambda e: (-e[0], e[1], e[2])):
        groups.union(i, j)
    total_trust = sum(trust[w] for w in workers)
    clusters = []
    for g in groups.groups():
        members = sorted((nodes[n] for n in g), key=lambda m: (workers.index(m[0]), m[1]))
        items = [anns[w]["items"][i] for w, i in members]
        boxes = np.array([a.box for a in items])
        weights = np.array([max(trust[w], MIN_WEIGHT) for w, _ in members])
        box = consensus_box(boxes, weights)
        ious = bev_iou_paired(boxes, np.repeat(box[None], len(items), axis=0))
        share = len(members) / len(workers)
        weighted = (sum(trust[w] for w, _ in members) / total_trust) if total_trust > 0 else share
        clusters.append(Cluster(
            frame=frame, box=box, class_name=_vote([a.class_name for a in items], weights),
            members=members, member_ious=ious, agreement=share, weighted_agreement=weighted,
            in_result=weighted > params.min_agreement,  # trust decides membership, as it decides the shape
        ))
    clusters.sort(key=lambda c: (float(c.box[0]), float(c.box[1])))
    return clusters


def link_tracks(clusters: list[Cluster], workers, anns, trust) -> None:
    """Consensus track ids: clusters linked by the workers' track ids, strongest links first, at
    most one cluster per frame in a track."""
    where = {}
    for ci, c in enumerate(clusters):
        for w, i in c.members:
            where[(w, i)] = ci
    weight: dict = {}
    for w in workers:
        tracks: dict = {}
        for i, a in enumerate(anns[w]["items"]):
            if a.track_id >= 0:
                tracks.setdefault(a.track_id, []).append(i)
        for idx in tracks.values():
            idx.sort(key=lambda i: sort_key(anns[w]["items"][i].frame))
            for i, j in zip(idx, idx[1:]):
                ci, cj = where[(w, i)], where[(w, j)]
                if ci != cj:
                    key = (min(ci, cj), max(ci, cj))
                    weight[key] = weight.get(key, 0.0) + max(trust[w], MIN_WEIGHT)
    groups = _Groups([repr(c.frame) for c in clusters])
    for (ci, cj), _ in sorted(weight.items(), key=lambda kv: (-kv[1], kv[0])):
        groups.union(ci, cj)
    tracks = sorted(groups.groups(), key=lambda g: min((sort_key(clusters[i].frame), i) for i in g))
    ids = _track_ids(tracks, clusters, anns, trust)
    for g, tid in zip(tracks, ids):
        for ci in g:
            clusters[ci].track_id = tid


def _track_ids(tracks, clusters, anns, trust) -> list[int]:
    """One id per consensus track: the workers' own id where it holds more than half of the track's
    boxes by trust (so a Van every worker calls 0 stays 0), first come first served; other tracks get
    the smallest ids no kept track has."""
    agreed: list[int | None] = []
    for g in tracks:
        tally: dict = {}
        total = 0.0
        for ci in g:
            for w, i in clusters[ci].members:
                weight = max(trust[w], MIN_WEIGHT)
                total += weight
                tid = anns[w]["items"][i].track_id
                if tid >= 0:
                    tally[tid] = tally.get(tid, 0.0) + weight
        best = min(tally, key=lambda t: (-tally[t], t)) if tally else None
        agreed.append(best if best is not None and tally[best] > 0.5 * total else None)
    out: list[int | None] = []
    taken: set = set()
    for tid in agreed:
        keep = tid is not None and tid not in taken
        out.append(tid if keep else None)
        if keep:
            taken.add(tid)
    fresh = 0
    for n, tid in enumerate(out):
        if tid is None:
            while fresh in taken:
                fresh += 1
            out[n] = fresh
            taken.add(fresh)
    return [int(t) for t in out]
