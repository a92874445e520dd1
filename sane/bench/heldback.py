"""A segmenter's scores on a project's held-back frames: what promotion (``promotion.decide``) compares.

The scores are the benchmarks' own, run on labelled ``sane.scene.Frame`` objects: the one-click
protocol (``sane.bench.oneclick.evaluate_oneclick``), the proposals' average precision
(``sane.bench.proposals.evaluate_proposals``: geometric proposals, ranked by a scorer) and the
point-wise foreground and class IoU (``sane.bench.segmentation.foreground_scores``). Each frame's
points are loaded once and kept while it is judged (held-back sets are small), and each frame is
segmented once per segmenter: the one-click, proposal and point-wise scores share the result.
"""

from __future__ import annotations

from dataclasses import replace

from sane.bench.oneclick import evaluate_oneclick
from sane.bench.proposals import evaluate_proposals
from sane.bench.segmentation import CachedSegmenter, ForegroundPool
from sane.errors import InputError
from sane.scene import Scene
from sane.segmentation.base import get_segmenter
from sane.segmentation.geometric import GeometricSegmenter
from sane.segmentation.targets import point_targets


class _Pinned:
    """A frame's point loader that loads once and then keeps the array."""

    def __init__(self, frame):
        self.frame = frame
        self.points = None

    def __call__(self):
        if self.points is None:
            self.points = self.frame.points
            self.frame.drop_points()
        return self.points


class _Judge:
    """The held-back frames, their point targets and the geometric proposer, shared by the
    segmenters scored on them."""

    def __init__(self, frames, min_points: int):
        frames = list(frames)
        if not frames:
            raise InputError("no held-back frames to score")
        self.min_points = int(min_points)
        self.frames = [_copy_pinned(f) for f in frames]
        self.scenes: list[Scene] = []
        for f in self.frames:  # consecutive frames of one scene stay one scene
            if not self.scenes or self.scenes[-1].scene_id != f.scene_id:
                self.scenes.append(Scene(f.scene_id, "heldback", []))
            self.scenes[-1].frames.append(f)
        self.proposer = CachedSegmenter(GeometricSegmenter())  # what propose_frame uses by default
        self._wrapped: dict[int, tuple[object, CachedSegmenter]] = {}  # one cache per segmenter object
        self._targets = None

    def targets(self):
        if self._targets is None:
            self._targets = [point_targets(f.points, f.labels.boxes, f.labels.classes, f.calib, f.labels.dontcare)
                             for f in self.frames]
        return self._targets

    def cached(self, segmenter):
        if segmenter is None:
            return None
        if isinstance(segmenter, str):
            segmenter = get_segmenter(segmenter)
        if isinstance(segmenter, CachedSegmenter):
            return segmenter
        if isinstance(segmenter, GeometricSegmenter) and segmenter == GeometricSegmenter():
            return self.proposer
        if id(segmenter) not in self._wrapped:
            self._wrapped[id(segmenter)] = (segmenter, CachedSegmenter(segmenter))
        return self._wrapped[id(segmenter)][1]

    def proposal_aps(self, scorers: dict) -> dict[str, float]:
        """Average precision of the geometric proposals ranked by each scorer (None: their
        geometric confidence); the proposals are made once for all the scorers."""
        pr = evaluate_proposals(self.scenes, {n: self.cached(s) for n, s in scorers.items()}, segmenter=self.proposer)
        return {n: pr["scorers"][n]["ap"] for n in scorers}

    def score(self, segmenter, scorer, proposal_ap: float) -> dict:
        seg = self.cached(segmenter)
        scr = self.cached(scorer)
        pool = ForegroundPool()
        for f, t in zip(self.frames, self.targets()):
            pool.add(seg.segment(f.points).class_ids, t)
        fg = pool.summary()
        oc = evaluate_oneclick(self.scenes, seg, None, self.min_points, dbscan=False)
        return {
            "frames": oc["frames"],
            "objects": oc["objects"],
            "oneclick_recall_50": oc["recall_50"],
            "oneclick_mean_iou": oc["mean_iou"],
            "proposal_ap": proposal_ap,
            "fg_iou": fg["fg_iou"],
            "class_iou": fg["class_iou"],
            "per_class": {c: {"objects": r["objects"], "recall_50": r["recall_50"], "mean_iou": r["mean_iou"]}
                          for c, r in oc["per_class"].items()},
            "segmenter": seg.name,
            "version": seg.version,
            "scorer": None if scr is None else scr.version,
        }


def _copy_pinned(frame):
    """The frame with a loader that keeps its points (the caller's frame is left as it was)."""
    return replace(frame, load_points=_Pinned(frame), _points=None)


def score_segmenter(frames, segmenter, *, scorer=None, min_points: int = 20) -> dict:
    """Scores of ``segmenter`` (a Segmenter or a registered name) on labelled frames.

    ``scorer``: the learned segmenter that ranks the geometric proposals for ``proposal_ap``
    (None: their geometric confidence). ``min_points``: one-click scores the reference objects
    with at least this many points. Keys: frames, objects, oneclick_recall_50, oneclick_mean_iou,
    proposal_ap, fg_iou, class_iou ({vehicle, pedestrian, cyclist}; None for a segmenter without
    classes), per_class ({class: {objects, recall_50, mean_iou}}, with the ``vehicle`` group),
    and segmenter, version and scorer (the scorer's version or None) to tell what was scored.
    """
    judge = _Judge(frames, min_points)
    return judge.score(segmenter, scorer, judge.proposal_aps({"scorer": scorer})["scorer"])


def score_model(frames, model_path, *, min_points: int = 20, confident: float = 0.8,
                far: float = 30.0) -> dict[str, dict]:
    """The scores (``score_segmenter``'s) of what a model file can change, on the same frames:
    "geometric" (no model: proposals ranked by their geometric confidence), "learned" (the model,
    ranking proposals too) and "hybrid" (the model and the geometric segmenter, proposals ranked
    by the model). Loads torch."""
    from sane.segmentation.hybrid import HybridSegmenter
    from sane.segmentation.learned import LearnedSegmenter

    judge = _Judge(frames, min_points)
    learned = CachedSegmenter(LearnedSegmenter(model=model_path))
    hybrid = CachedSegmenter(HybridSegmenter(learned, judge.proposer, confident=confident, far=far))
    aps = judge.proposal_aps({"geometric": None, "learned": learned})
    out = {"geometric": judge.score(judge.proposer, None, aps["geometric"]),
           "learned": judge.score(learned, learned, aps["learned"]),
           "hybrid": judge.score(hybrid, learned, aps["learned"])}
    for seg in (learned, hybrid, judge.proposer):
        seg.cache.clear()
    return out
