"""``python -m sane.bench segmentation --data DIR``: the segmenters compared, point-wise and for one-click.

For each segmenter (``geometric``, ``ce``, ``denoise`` by default):
- ``fg_iou``: foreground IoU (any class vs background) over every frame's points that have a
  target (``sane.segmentation.targets``: inside camera 2's image, outside DontCare regions and Misc
  boxes; in-box points on the ground count as background), pooled over all frames. Also
  ``fg_precision``, ``fg_recall`` and, for segmenters that give classes, ``class_iou``.
- ``oneclick_*``: the one-click protocol of ``sane.bench.oneclick.evaluate_oneclick`` run with this
  segmenter (same clicks, same scoring).
- ``ms_per_frame``: mean wall time of ``segment`` per frame.
Each frame is segmented once per segmenter; the one-click run reuses that result.
``best_oneclick`` names the segmenter with the highest one-click recall at 0.5 (mean IoU breaks
ties). ``--model-ce`` / ``--model-denoise`` benchmark other model files (held-out models).
"""

from __future__ import annotations

import hashlib
import time

import numpy as np

from sane.bench.oneclick import evaluate_oneclick
from sane.io import load_dataset
from sane.segmentation.base import BACKGROUND, CLASS_NAMES, get_segmenter
from sane.segmentation.targets import IGNORE, point_targets


class CachedSegmenter:
    """A segmenter that remembers its result per point array (one-click re-asks per frame)."""

    def __init__(self, seg):
        self.seg = seg
        self.name = getattr(seg, "name", type(seg).__name__)
        self.version = getattr(seg, "version", "")
        self.cache: dict[str, object] = {}
        self.seconds: list[float] = []

    @staticmethod
    def _key(points: np.ndarray) -> str:
        a = np.ascontiguousarray(points)
        return f"{a.shape}:{hashlib.sha1(a.tobytes()).hexdigest()}"

    def segment(self, points):
        key = self._key(points)
        if key not in self.cache:
            t0 = time.perf_counter()
            self.cache[key] = self.seg.segment(points)
            self.seconds.append(time.perf_counter() - t0)
        return self.cache[key]


def foreground_scores(pred_ids: np.ndarray, targets: np.ndarray) -> dict:
    """Pooled counts for foreground IoU and, per class, class IoU, over points with a target."""
    keep = targets != IGNORE
    t, p = targets[keep], pred_ids[keep].astype(np.int64)
    tf, pf = t != BACKGROUND, p != BACKGROUND
    out = {"tp": int(np.sum(tf & pf)), "fp": int(np.sum(~tf & pf)), "fn": int(np.sum(tf & ~pf))}
    for c in CLASS_NAMES:
        if c == BACKGROUND:
            continue
        tc, pc = t == c, p == c
        out[f"c{c}"] = (int(np.sum(tc & pc)), int(np.sum(tc | pc)))
    return out


class ForegroundPool:
    """``foreground_scores`` pooled over frames: add each frame's prediction, then ``summary``."""

    def __init__(self):
        self.tot = {"tp": 0, "fp": 0, "fn": 0}
        self.cls = {c: [0, 0] for c in CLASS_NAMES if c != BACKGROUND}
        self.has_classes = False  # whether any point got an object class (not only UNKNOWN_FOREGROUND)

    def add(self, pred_ids: np.ndarray, targets: np.ndarray) -> None:
        sc = foreground_scores(pred_ids, targets)
        for k in self.tot:
            self.tot[k] += sc[k]
        for c in self.cls:
            self.cls[c][0] += sc[f"c{c}"][0]
            self.cls[c][1] += sc[f"c{c}"][1]
        self.has_classes |= bool(np.any(pred_ids > BACKGROUND))

    def summary(self) -> dict:
        """fg_iou, fg_precision, fg_recall, and class_iou per class name (None without classes)."""
        tp, fp, fn = self.tot["tp"], self.tot["fp"], self.tot["fn"]
        classes = {CLASS_NAMES[c]: _ratio(i, u) for c, (i, u) in self.cls.items()} if self.has_classes else None
        return {"fg_iou": _ratio(tp, tp + fp + fn), "fg_precision": _ratio(tp, tp + fp),
                "fg_recall": _ratio(tp, tp + fn), "class_iou": classes}


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b else 0.0


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="a labelled data folder (any supported layout)")
    parser.add_argument("--segmenters", default="geometric,ce,denoise",
                        help="comma-separated segmenter names (default geometric,ce,denoise)")
    parser.add_argument("--model-ce", default=None, help="model file for ce (default: the shipped one)")
    parser.add_argument("--model-denoise", default=None,
                        help="model file for denoise (default: the shipped one)")
    parser.add_argument("--fg-threshold", type=float, default=None,
                        help="override the learned models' stored foreground threshold")
    parser.add_argument("--class-threshold", type=float, default=None,
                        help="override the learned models' stored class threshold")
    parser.add_argument("--min-points", type=int, default=20,
                        help="one-click scores reference boxes with at least this many points")


def evaluate_segmenters(scenes, segmenters: dict, min_points: int = 20) -> dict:
    """The benchmark's result for already built segmenters {name: Segmenter}."""
    frames = [f for s in scenes for f in s.frames]
    targets = []
    for f in frames:
        lab = f.labels
        targets.append(point_targets(f.points, lab.boxes, lab.classes, f.calib, lab.dontcare))
        f.drop_points()
    result = {"frames": len(frames), "segmenters": {}}
    for name, seg in segmenters.items():
        cached = CachedSegmenter(seg)
        pool = ForegroundPool()
        for f, t in zip(frames, targets):
            res = cached.segment(f.points)
            f.drop_points()
            pool.add(res.class_ids, t)
        fg = pool.summary()
        oc = evaluate_oneclick(scenes, cached, None, min_points, dbscan=False)
        entry = {
            "fg_iou": fg["fg_iou"],
            "oneclick_mean_iou": oc["mean_iou"],
            "oneclick_recall_50": oc["recall_50"],
            "ms_per_frame": float(np.mean(cached.seconds) * 1000.0) if cached.seconds else 0.0,
            "fg_precision": fg["fg_precision"],
            "fg_recall": fg["fg_recall"],
            "oneclick_std_iou": oc["std_iou"],
            "oneclick_recall_70": oc["recall_70"],
            "oneclick_objects": oc["objects"],
            "version": cached.version,
        }
        if fg["class_iou"] is not None:
            entry["class_iou"] = fg["class_iou"]
        model = getattr(seg, "path", None)
        if model:
            entry["model"] = model
            entry["fg_threshold"] = getattr(seg, "fg_threshold", None)
            entry["class_threshold"] = getattr(seg, "class_threshold", None)
        result["segmenters"][name] = entry
        cached.cache.clear()
    if result["segmenters"]:
        result["best_oneclick"] = max(
            result["segmenters"],
            key=lambda n: (result["segmenters"][n]["oneclick_recall_50"],
                           result["segmenters"][n]["oneclick_mean_iou"]))
    return result


def run(args) -> dict:
    scenes = load_dataset(args.data)
    models = {"ce": args.model_ce, "denoise": args.model_denoise}
    segmenters = {}
    for name in [s.strip() for s in args.segmenters.split(",") if s.strip()]:
        kwargs = {"model": models[name]} if models.get(name) else {}
        if name in models and args.fg_threshold is not None:
            kwargs["fg_threshold"] = args.fg_threshold
        if name in models and args.class_threshold is not None:
            kwargs["class_threshold"] = args.class_threshold
        segmenters[name] = get_segmenter(name, **kwargs)
    out = evaluate_segmenters(scenes, segmenters, args.min_points)
    out["data"] = str(args.data)
    out["min_points"] = args.min_points
    return out
