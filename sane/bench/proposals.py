"""``python -m sane.bench proposals --data DIR``: are the proposals the tool shows real objects?

Every frame: the automatic proposals (``sane.proposals.propose_frame``, geometric segmenter, the
one-click fit per cluster), then each scorer's score per proposal: ``none`` is the geometric
segmenter's mean confidence, a learned segmenter's is ``objectness`` (the share of the proposal's
points it calls an object). Only proposals the tool could show are evaluated: at least
``--min-points`` points, the centre inside camera 2's image (KITTI labels nothing else) and outside
DontCare regions. A proposal is true when its BEV IoU with a labelled box (any class but DontCare)
is at least ``--match-iou``.

Per scorer: ``ap`` (average precision of the ranking by score), and at ``--min-score`` (what the
tool hides): ``shown_per_frame``, ``precision``, ``true_kept`` (share of the true proposals still
shown) and ``object_recall_50`` (share of the scored reference objects, >= 20 points, with a shown
proposal of BEV IoU >= 0.5; ``object_recall_50_ceiling`` is the same with nothing hidden), plus
``ms_per_frame`` of the scorer; ``sweep`` gives the same figures at other thresholds. ``best_ap``
names the scorer with the highest ``ap``.

``--model-server URL``: the proposals are a model server's answers (docs/model-server.md, the
platform's client and validation), judged the same way under the scorer name ``model-server``, its
``ms_per_frame`` the round trip; ``python -m sane.serve`` answers the in-process proposals, so its
figures equal ``--scorers ce``'s (the reference server's default scorer).
"""

from __future__ import annotations

import time

import numpy as np

from sane.io import load_dataset
from sane.iou import bev_iou_matrix
from sane.metrics import evaluable, scored_objects
from sane.proposals import MIN_SHOWN_SCORE, NO_SCORER, objectness, propose_frame
from sane.segmentation import get_segmenter

SHOWN_MIN_POINTS = 40  # the annotation tool's rule (static/annotate/proposals.js PROPOSAL_MIN_POINTS)
SWEEP = (0.05, 0.1, 0.2, 0.3, 0.5)  # other thresholds reported, to pick one on a held-out folder


def average_precision(scores: np.ndarray, truth: np.ndarray) -> float:
    """Mean of the precision at each true item, ranked by score (ties keep input order)."""
    if not truth.any():
        return 0.0
    order = np.argsort(-scores, kind="stable")
    hits = truth[order]
    precision = np.cumsum(hits) / np.arange(1, hits.size + 1)
    return float(precision[hits].sum() / hits.sum())


def evaluate_proposals(scenes, scorers: dict, min_score: float = MIN_SHOWN_SCORE, match_iou: float = 0.3,
                       min_points: int = SHOWN_MIN_POINTS, segmenter=None, proposer=None) -> dict:
    """The benchmark's result for already built scorers {name: Segmenter or None (geometric)}.

    ``segmenter``: what proposes (``propose_frame``'s; None: the default geometric one), given
    by a caller that reuses its segmentation elsewhere (held-back judging). ``proposer``: a
    callable ``(frame) -> (FrameProposals, seconds)`` that proposes instead (a model server): its
    scores are those of the scorers named with None."""
    per = {name: {"scores": [], "seconds": []} for name in scorers}
    truth_all, obj_ious, n_objects, ceiling = [], [], 0, 0
    for scene in scenes:
        for frame in scene.frames:
            points = frame.points
            if proposer is not None:
                prop, took = proposer(frame)
                for name, scorer in scorers.items():
                    if scorer is None:
                        per[name]["seconds"].append(took)
            else:
                prop = propose_frame(points, segmenter)
            lab = frame.labels
            ref_keep = [m for m, c in enumerate(lab.classes) if c != "DontCare"]
            ref = np.asarray(lab.boxes, dtype=np.float64).reshape(-1, 7)[ref_keep]
            mask = evaluable(frame, prop.boxes, prop.point_counts, min_points)
            boxes = prop.boxes[mask]
            iou = bev_iou_matrix(boxes, ref) if len(boxes) and len(ref) else np.zeros((len(boxes), len(ref)))
            truth = iou.max(axis=1) >= match_iou if iou.shape[1] else np.zeros(len(boxes), dtype=bool)
            scored, _ = scored_objects(points, lab.boxes, lab.classes, 20)
            if frame.calib is not None and len(scored):
                scored = scored[frame.calib.in_image(np.asarray(lab.boxes)[scored, :3])]
            obj_iou = bev_iou_matrix(boxes, np.asarray(lab.boxes)[scored]) if len(boxes) and len(scored) \
                else np.zeros((len(boxes), len(scored)))
            n_objects += len(scored)
            ceiling += int((obj_iou >= 0.5).any(axis=0).sum()) if obj_iou.size else 0
            truth_all.append(truth)
            obj_ious.append(obj_iou)
            members = [m for m, k in zip(prop.members, mask) if k]
            for name, scorer in scorers.items():
                if scorer is None:
                    s = prop.scores[mask]
                else:
                    t0 = time.perf_counter()
                    result = scorer.segment(points)
                    per[name]["seconds"].append(time.perf_counter() - t0)
                    s = np.array([objectness(result, m) for m in members], dtype=np.float64)
                per[name]["scores"].append(s)
            frame.drop_points()
    truth = np.concatenate(truth_all) if truth_all else np.zeros(0, dtype=bool)
    out = {"frames": len(truth_all), "proposals_evaluated": int(truth.size), "true_proposals": int(truth.sum()),
           "objects": n_objects, "object_recall_50_ceiling": round(_ratio(ceiling, n_objects), 4),
           "min_score": min_score, "match_iou": match_iou, "min_points": min_points, "scorers": {}}
    for name, acc in per.items():
        s = np.concatenate(acc["scores"]) if acc["scores"] else np.zeros(0)
        at = {t: _shown_figures(acc["scores"], truth_all, obj_ious, t, n_objects) for t in sorted({min_score, *SWEEP})}
        out["scorers"][name] = {
            "ap": round(average_precision(s, truth), 4), **at[min_score],
            "ms_per_frame": round(float(np.mean(acc["seconds"]) * 1000.0), 1) if acc["seconds"] else 0.0,
            "sweep": {f"{t:g}": at[t] for t in SWEEP},
        }
    if out["scorers"]:
        out["best_ap"] = max(out["scorers"], key=lambda n: out["scorers"][n]["ap"])
    return out


def _shown_figures(scores, truths, obj_ious, threshold: float, n_objects: int) -> dict:
    """What the tool shows when it hides proposals scoring below ``threshold``."""
    shown = true_shown = found = 0
    for s, truth, obj_iou in zip(scores, truths, obj_ious):
        keep = s >= threshold
        shown += int(keep.sum())
        true_shown += int((keep & truth).sum())
        if obj_iou.size:
            found += int((obj_iou[keep] >= 0.5).any(axis=0).sum())
    n_true = int(sum(int(t.sum()) for t in truths))
    return {"shown_per_frame": round(shown / max(len(scores), 1), 2), "precision": round(_ratio(true_shown, shown), 4),
            "true_kept": round(_ratio(true_shown, n_true), 4), "object_recall_50": round(_ratio(found, n_objects), 4)}


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b else 0.0


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="a labelled data folder (any supported layout)")
    parser.add_argument("--scorers", default="none,ce,denoise",
                        help="comma-separated: none (geometric confidence) and learned segmenter names")
    parser.add_argument("--model-ce", default=None, help="model file for ce (default: the shipped one)")
    parser.add_argument("--model-denoise", default=None, help="model file for denoise (default: the shipped one)")
    parser.add_argument("--min-score", type=float, default=MIN_SHOWN_SCORE,
                        help=f"the score below which the tool hides a proposal (default {MIN_SHOWN_SCORE})")
    parser.add_argument("--match-iou", type=float, default=0.3,
                        help="BEV IoU with a labelled box that makes a proposal true (default 0.3)")
    parser.add_argument("--min-points", type=int, default=SHOWN_MIN_POINTS,
                        help=f"evaluate proposals with at least this many points (default {SHOWN_MIN_POINTS})")
    parser.add_argument("--model-server", default=None, metavar="URL",
                        help="judge a model server's answers instead (scorer name model-server; --scorers ignored)")
    parser.add_argument("--model-server-token", default=None, help="its token (default: SANE_MODEL_SERVER_TOKEN)")


def server_proposer(url: str, token: str = ""):
    """``evaluate_proposals``'s proposer for a model server: each frame asked through the platform's
    client (points inline, lossless), its answer validated by the contract."""
    from sane.modelserver import encode_points
    from sane.modelserver.client import ModelServerClient
    from sane.proposals import FrameProposals

    client = ModelServerClient(url, token=token, timeout=120.0, name="bench")
    client.health()
    version = client.setup("bench")["model_version"]

    def propose(frame):
        task = {"id": "bench", "data": {"points": encode_points(frame.points), "pose": None, "sensor": None}}
        t0 = time.perf_counter()
        (pred,) = client.predict([task], model_version=version)
        took = time.perf_counter() - t0
        empty = np.zeros(0, dtype=np.int8)
        return FrameProposals(pred.boxes, pred.classes, pred.scores, pred.point_counts, empty, model_name=version), took

    return propose, version


def run(args) -> dict:
    scenes = load_dataset(args.data)
    if getattr(args, "model_server", None):
        import os

        token = args.model_server_token or os.environ.get("SANE_MODEL_SERVER_TOKEN", "")
        proposer, version = server_proposer(args.model_server, token)
        out = evaluate_proposals(scenes, {"model-server": None}, args.min_score, args.match_iou, args.min_points,
                                 proposer=proposer)
        out["data"] = str(args.data)
        out["model_server"] = {"url": args.model_server, "model_version": version}
        return out
    models = {"ce": args.model_ce, "denoise": args.model_denoise}
    scorers = {}
    for name in [s.strip() for s in args.scorers.split(",") if s.strip()]:
        if name == NO_SCORER:
            scorers[name] = None
        else:
            scorers[name] = get_segmenter(name, **({"model": models[name]} if models.get(name) else {}))
    out = evaluate_proposals(scenes, scorers, args.min_score, args.match_iou, args.min_points)
    out["data"] = str(args.data)
    for name in ("ce", "denoise"):
        if models.get(name) and name in scorers:
            out["scorers"][name]["model"] = models[name]
    return out
