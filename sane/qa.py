"""Quality assurance of multi-worker annotations: matching, consensus, agreement and gold scores.

Why this shape: several workers annotate the same frames; nothing says which of them is right, so
their boxes are first grouped into *clusters* (one per object and frame) and a robust *consensus*
box is taken from each cluster. Workers are then scored two ways, the paper's way (BEV IoU with
IoU = 0 left out of the mean and STD, recall at IoU >= 0.5 over every object, via
``sane.metrics.summarize_ious``): against the consensus (agreement) and, on gold frames,
against reference boxes.

- Matching two box sets on a frame is a Hungarian assignment on BEV IoU (``match_boxes``).
- Clusters: every pair of workers is matched frame by frame; matched pairs are merged greedily,
  best IoU first, never putting two boxes of one worker in one cluster. Greedy on all pairs (not
  worker after worker) makes the result independent of the order workers are listed in, so an
  outlier listed first cannot split everybody else's cluster.
- Consensus box: the trust-weighted median of each parameter (one outlier of three cannot move
  it), yaw taken on the circle: the axis from the weighted circular median, blind to pi flips,
  and the heading from the weighted vote of the members (a box drawn front-to-back is the same
  footprint).
- Consensus tracks: clusters of different frames are linked by the workers' own track ids, the
  links most workers agree on first, at most one cluster per frame in a track.
- Track consistency (ID switches, fragmentations, fragmented and merged tracks) is measured
  against the consensus tracks and, when the reference has track ids, against the reference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Hashable, Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from sane.metrics import summarize_ious
from sane.boxes import as_boxes, wrap_yaw
from sane.errors import InputError
from sane.iou import bev_iou_matrix, bev_iou_paired

QA_VERSION = "qa-1"
DEFAULT_TRUST = 1.0
_MIN_WEIGHT = 1e-6  # a zero-trust worker still counts in agreement, not in the consensus shape


@dataclass(frozen=True)
class QAParams:
    """Thresholds of the QA module (recorded in every report)."""

    match_iou: float = 0.3  # two workers' boxes are the same object at BEV IoU >= this
    score_iou: float = 0.0  # a box matches a reference/consensus box at IoU > this (0: any overlap)
    min_agreement: float = 0.5  # a cluster is in the result when MORE than this share of workers has it

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Annotation:
    """One box of one worker (or of the reference) on one frame."""

    frame: Hashable
    track_id: int
    class_name: str
    box: np.ndarray


@dataclass
class Match:
    """Hungarian pairs (index into A, index into B, BEV IoU), sorted by index into A."""

    rows: np.ndarray
    cols: np.ndarray
    ious: np.ndarray

    def __len__(self) -> int:
        return int(self.rows.size)


@dataclass
class Cluster:
    """Boxes of different workers on one frame that show the same object, and their consensus."""

    frame: Hashable
    box: np.ndarray  # (7,) consensus
    class_name: str
    members: list[tuple[str, int]]  # (worker, index into that worker's annotations)
    member_ious: np.ndarray  # each member's BEV IoU with the consensus box
    agreement: float  # share of workers with a box in the cluster
    weighted_agreement: float  # share of the total trust
    in_result: bool  # agreement above params.min_agreement
    track_id: int = -1  # consensus track

    def to_dict(self, index: int) -> dict:
        return {
            "cluster": index,
            "frame": _jsonable(self.frame),
            "box": [float(v) for v in self.box],
            "class": self.class_name,
            "track_id": int(self.track_id),
            "support": len(self.members),
            "agreement": float(self.agreement),
            "weighted_agreement": float(self.weighted_agreement),
            "in_result": bool(self.in_result),
            "members": [{"worker": w, "index": int(i), "iou": float(iou)}
                        for (w, i), iou in zip(self.members, self.member_ious)],
        }


@dataclass
class QAResult:
    """Everything ``aggregate`` finds for one task; ``to_dict`` is plain JSON."""

    workers: list[str]
    clusters: list[Cluster]
    agreement: dict[str, dict]  # worker -> summary vs consensus (+ "ious", "boxes", "extra_boxes")
    agreement_tracks: dict[str, dict]  # worker -> track consistency vs consensus tracks
    gold: dict[str, dict] = field(default_factory=dict)  # worker -> summary vs reference (+ "ious")
    gold_tracks: dict[str, dict] = field(default_factory=dict)
    consensus_gold: dict | None = None  # the result clusters vs reference
    gold_frames: list = field(default_factory=list)
    params: QAParams = field(default_factory=QAParams)
    trust: dict[str, float] = field(default_factory=dict)

    def result_clusters(self) -> list[Cluster]:
        return [c for c in self.clusters if c.in_result]

    def to_dict(self) -> dict:
        return {
            "version": QA_VERSION,
            "params": self.params.to_dict(),
            "workers": list(self.workers),
            "trust": {w: float(t) for w, t in self.trust.items()},
            "clusters": [c.to_dict(i) for i, c in enumerate(self.clusters)],
            "agreement": self.agreement,
            "agreement_tracks": self.agreement_tracks,
            "gold_frames": [_jsonable(f) for f in self.gold_frames],
            "gold": self.gold,
            "gold_tracks": self.gold_tracks,
            "consensus_gold": self.consensus_gold,
        }


# --- small robust statistics --------------------------------------------------------------------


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
    axis = ref + weighted_median(folded, w)
    if w[backwards].sum() > w[~backwards].sum():
        axis += np.pi
    return float(wrap_yaw(axis))


def consensus_box(boxes, weights=None) -> np.ndarray:
    """(7,) consensus of (K, 7) boxes: weighted median per parameter, yaw by ``consensus_yaw``."""
    b = as_boxes(boxes, name="cluster boxes")
    if b.shape[0] == 0:
        raise InputError("consensus_box of no boxes")
    w = np.ones(b.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    out = np.array([weighted_median(b[:, k], w) for k in range(6)] + [consensus_yaw(b[:, 6], w)])
    return out


# --- matching and scoring -----------------------------------------------------------------------


def match_boxes(boxes_a, boxes_b, min_iou: float = 0.0) -> Match:
    """Hungarian assignment maximising total BEV IoU; pairs kept at IoU > 0 and >= ``min_iou``."""
    a = as_boxes(boxes_a, name="boxes A")
    b = as_boxes(boxes_b, name="boxes B")
    empty = Match(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if a.shape[0] == 0 or b.shape[0] == 0:
        return empty
    iou = bev_iou_matrix(a, b)
    rows, cols = linear_sum_assignment(iou, maximize=True)
    vals = iou[rows, cols]
    keep = (vals > 0.0) & (vals >= min_iou)
    return Match(rows[keep].astype(np.int64), cols[keep].astype(np.int64), vals[keep])


def score_boxes(boxes, reference, min_iou: float = 0.0) -> np.ndarray:
    """(M,) IoU of each reference box with the box matched to it, 0 where none is."""
    ref = as_boxes(reference, name="reference boxes")
    out = np.zeros(ref.shape[0])
    m = match_boxes(boxes, ref, min_iou)
    out[m.cols] = m.ious
    return out


def summarize(ious) -> dict:
    """The paper's figures of a list of per-object IoUs (the shared protocol's rule)."""
    return summarize_ious(ious)


def quality(summary: Mapping | None) -> float | None:
    """One number in [0, 1] for ranking and trust: the mean of mean IoU and recall@0.5."""
    if not summary or not summary.get("objects"):
        return None
    return 0.5 * (float(summary["mean_iou"]) + float(summary["recall_50"]))


def trust_update(prior: float, gold: Mapping | None = None, agreement: Mapping | None = None,
                 rate: float = 0.3, gold_weight: float = 0.7) -> float:
    """Move a worker's trust towards the evidence of one task (gold counts more than agreement).

    An exponential moving average: a single task cannot make or break a worker, a run of them can.
    """
    q_gold, q_agree = quality(gold), quality(agreement)
    if q_gold is None and q_agree is None:
        return float(prior)
    if q_gold is None:
        evidence = q_agree
    elif q_agree is None:
        evidence = q_gold
    else:
        evidence = gold_weight * q_gold + (1.0 - gold_weight) * q_agree
    return float(np.clip((1.0 - rate) * prior + rate * evidence, 0.0, 1.0))


def track_consistency(instances: Iterable[tuple]) -> dict:
    """ID consistency of a hypothesis against ground-truth tracks (MOT-style counts).

    ``instances``: one (frame, gt_track, hyp_track or None) per ground-truth box, None where no
    hypothesis box matched it. Ground-truth boxes with gt_track < 0 are ignored; hypothesis track
    -1 counts as matched with no identity (never a switch).
      id_switches: a matched hyp id differs from the previous matched one of the same gt track;
      fragmentations: a matched run of a gt track interrupted and resumed later;
      fragmented_tracks: gt tracks covered by more than one hyp id;
      merged_tracks: hyp ids that cover more than one gt track.
    """
    by_track: dict = {}
    for frame, gt, hyp in instances:
        if gt is None or int(gt) < 0:
            continue
        by_track.setdefault(int(gt), []).append((frame, hyp))
    switches = frags = fragmented = 0
    covered: dict = {}
    for gt, seq in by_track.items():
        seq.sort(key=lambda fh: _sort_key(fh[0]))
        ids = set()
        last = None
        runs = 0
        prev_matched = False
        for _, hyp in seq:
            matched = hyp is not None
            if matched and not prev_matched:
                runs += 1
            prev_matched = matched
            if matched and int(hyp) >= 0:
                if last is not None and int(hyp) != last:
                    switches += 1
                last = int(hyp)
                ids.add(last)
                covered.setdefault(last, set()).add(gt)
        frags += max(runs - 1, 0)
        fragmented += len(ids) > 1
    return {
        "tracks": len(by_track),
        "id_switches": int(switches),
        "fragmentations": int(frags),
        "fragmented_tracks": int(fragmented),
        "merged_tracks": int(sum(len(g) > 1 for g in covered.values())),
    }


# --- aggregation ----------------------------------------------------------------------------------


def _sort_key(frame):
    return (0, frame, "") if isinstance(frame, (int, np.integer, float)) else (1, 0, str(frame))


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    return value


def _annotations(items, name: str) -> list[Annotation]:
    out = []
    for n, item in enumerate(items or ()):
        if isinstance(item, Annotation):
            frame, tid, cls, box = item.frame, item.track_id, item.class_name, item.box
        elif isinstance(item, Mapping):
            try:
                frame, box = item["frame"], item["box"]
            except KeyError as exc:
                raise InputError(f"{name} item {n} lacks {exc.args[0]!r}") from None
            tid, cls = item.get("track_id", -1), item.get("class", item.get("class_name", ""))
        else:
            try:
                frame, tid, cls, box = item
            except (TypeError, ValueError):
                raise InputError(f"{name} item {n} must be (frame, track_id, class, box)") from None
        box = as_boxes(box, name=f"{name} item {n} box")
        if box.shape[0] != 1:
            raise InputError(f"{name} item {n}: box must be 7 numbers")
        out.append(Annotation(_jsonable(frame), int(-1 if tid is None else tid), str(cls), box[0]))
    return out


def _by_frame(anns: Sequence[Annotation]) -> dict:
    out: dict = {}
    for i, a in enumerate(anns):
        out.setdefault(a.frame, []).append(i)
    return out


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


def _cluster_frame(frame, workers, anns, trust, params) -> list[Cluster]:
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
        weights = np.array([max(trust[w], _MIN_WEIGHT) for w, _ in members])
        box = consensus_box(boxes, weights)
        ious = bev_iou_paired(boxes, np.repeat(box[None], len(items), axis=0))
        share = len(members) / len(workers)
        clusters.append(Cluster(
            frame=frame, box=box, class_name=_vote([a.class_name for a in items], weights),
            members=members, member_ious=ious, agreement=share,
            weighted_agreement=(sum(trust[w] for w, _ in members) / total_trust) if total_trust > 0 else share,
            in_result=share > params.min_agreement,
        ))
    clusters.sort(key=lambda c: (float(c.box[0]), float(c.box[1])))
    return clusters


def _link_tracks(clusters: list[Cluster], workers, anns, trust) -> None:
    """Consensus track ids: clusters linked by the workers' track ids, strongest links first."""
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
            idx.sort(key=lambda i: _sort_key(anns[w]["items"][i].frame))
            for i, j in zip(idx, idx[1:]):
                ci, cj = where[(w, i)], where[(w, j)]
                if ci != cj:
                    key = (min(ci, cj), max(ci, cj))
                    weight[key] = weight.get(key, 0.0) + max(trust[w], _MIN_WEIGHT)
    groups = _Groups([repr(c.frame) for c in clusters])
    for (ci, cj), _ in sorted(weight.items(), key=lambda kv: (-kv[1], kv[0])):
        groups.union(ci, cj)
    tracks = sorted(groups.groups(), key=lambda g: min((_sort_key(clusters[i].frame), i) for i in g))
    for tid, g in enumerate(tracks):
        for ci in g:
            clusters[ci].track_id = tid


def _score_against(anns_w, frames, targets: dict, min_iou: float):
    """IoUs of every target box (per frame: (boxes, track ids)) against one worker's boxes, and
    the track-consistency instances (frame, target track, worker track or None)."""
    ious, instances = [], []
    for f in frames:
        t_boxes, t_tracks = targets.get(f, (np.zeros((0, 7)), []))
        if len(t_tracks) == 0:
            continue
        mine = anns_w.get(f, [])
        h_boxes = np.array([anns_w["items"][i].box for i in mine]).reshape(-1, 7)
        m = match_boxes(h_boxes, t_boxes, min_iou)
        frame_ious = np.zeros(len(t_tracks))
        frame_ious[m.cols] = m.ious
        hyp = [None] * len(t_tracks)
        for r, c in zip(m.rows, m.cols):
            hyp[c] = anns_w["items"][mine[r]].track_id
        ious.extend(frame_ious.tolist())
        instances.extend((f, t, h) for t, h in zip(t_tracks, hyp))
    return ious, instances


def _summary(ious) -> dict:
    out = summarize(ious)
    out["ious"] = [float(v) for v in ious]
    return out


def aggregate(submissions, reference=None, trust: Mapping | None = None, *, gold_frames=None,
              params: QAParams | None = None) -> QAResult:
    """Aggregate one task's submissions.

    submissions: {worker: [(frame, track_id, class, box), ...]} (or a list, workers named "0",
    "1", ...); items may also be ``Annotation`` or dicts with frame/track_id/class/box.
    reference: optional list of items of the same shape (gold boxes); gold_frames: the frames it
    covers (default: the frames it has boxes on; a gold frame with no box scores extra boxes only
    through agreement). trust: {worker: weight >= 0} for the consensus (default 1 each).
    """
    params = params or QAParams()
    if isinstance(submissions, Mapping):
        named = [(str(k), v) for k, v in submissions.items()]
    else:
        named = [(str(k), v) for k, v in enumerate(submissions)]
    workers = [w for w, _ in named]
    if len(set(workers)) != len(workers):
        raise InputError("worker names must be unique")
    if not workers:
        raise InputError("aggregate needs at least one worker's submission")
    trust_map = {}
    for w in workers:
        t = float((trust or {}).get(w, DEFAULT_TRUST))
        if not np.isfinite(t) or t < 0:
            raise InputError(f"trust of worker {w} must be a finite number >= 0")
        trust_map[w] = t
    anns = {}
    frames = set()
    for w, items in named:
        parsed = _annotations(items, f"worker {w}")
        d = _by_frame(parsed)
        for f, idx in d.items():
            if len({parsed[i].track_id for i in idx if parsed[i].track_id >= 0}) < \
                    sum(parsed[i].track_id >= 0 for i in idx):
                raise InputError(f"worker {w} has two boxes of one track on frame {f!r}")
        frames.update(d)
        anns[w] = {"items": parsed, **d}
    frames = sorted(frames, key=_sort_key)

    clusters: list[Cluster] = []
    for f in frames:
        clusters.extend(_cluster_frame(f, workers, anns, trust_map, params))
    _link_tracks(clusters, workers, anns, trust_map)

    # agreement: each worker against the result clusters
    result_targets: dict = {}
    for c in clusters:
        if c.in_result:
            boxes, tracks = result_targets.setdefault(c.frame, ([], []))
            boxes.append(c.box)
            tracks.append(c.track_id)
    result_targets = {f: (np.array(b).reshape(-1, 7), t) for f, (b, t) in result_targets.items()}
    agreement, agreement_tracks = {}, {}
    for w in workers:
        ious, inst = [], []
        extra = 0
        for c in clusters:
            mine = [k for k, (mw, _) in enumerate(c.members) if mw == w]
            if not c.in_result:
                extra += len(mine)
                continue
            if mine:
                item = anns[w]["items"][c.members[mine[0]][1]]
                ious.append(float(c.member_ious[mine[0]]))
                inst.append((c.frame, c.track_id, item.track_id))
            else:
                ious.append(0.0)
                inst.append((c.frame, c.track_id, None))
        agreement[w] = {**_summary(ious), "boxes": len(anns[w]["items"]), "extra_boxes": int(extra)}
        agreement_tracks[w] = track_consistency(inst)

    result = QAResult(workers, clusters, agreement, agreement_tracks, params=params, trust=trust_map)
    if reference is None:
        return result

    ref = _annotations(reference, "reference")
    gold = sorted(set(gold_frames) if gold_frames is not None else {a.frame for a in ref}, key=_sort_key)
    gold_set = set(gold)
    targets: dict = {}
    for a in ref:
        if a.frame in gold_set:
            boxes, tracks = targets.setdefault(a.frame, ([], []))
            boxes.append(a.box)
            tracks.append(a.track_id)
    targets = {f: (np.array(b).reshape(-1, 7), t) for f, (b, t) in targets.items()}
    result.gold_frames = gold
    for w in workers:
        ious, inst = _score_against(anns[w], gold, targets, params.score_iou)
        result.gold[w] = _summary(ious)
        result.gold_tracks[w] = track_consistency(inst)
    cons_items = [Annotation(c.frame, c.track_id, c.class_name, c.box) for c in clusters if c.in_result]
    cons = {"items": cons_items, **_by_frame(cons_items)}
    ious, inst = _score_against(cons, gold, targets, params.score_iou)
    result.consensus_gold = {**_summary(ious), "tracks": track_consistency(inst)}
    return result
