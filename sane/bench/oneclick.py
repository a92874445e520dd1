"""``python -m sane.bench oneclick --data DIR``: one-click accuracy and latency on real frames.

Every frame of every scene of DIR: build the frame context once (timed apart), click every scored
object at the protocol's simulated click (``sane.metrics``), score the box by BEV IoU, and
time scikit-learn's DBSCAN (SAnE/Latte's eps=0.45, min_samples=30) on the bird's-eye foreground of
the whole frame: the per-click cost the paper replaced, measured in the same run on the same
points. ``evaluate_oneclick`` is reused by the segmentation benchmark with other segmenters.
"""

from __future__ import annotations

import time

import numpy as np

from sane.io import load_dataset
from sane.iou import bev_iou
from sane.metrics import (
    per_class_summary,
    percentile_ms,
    scored_objects,
    simulated_click,
    summarize_ious,
)
from sane.oneclick import OneClickParams, build_context, one_click
from sane.segmentation.base import get_segmenter

DBSCAN_EPS = 0.45
DBSCAN_MIN_SAMPLES = 30


def dbscan_frame_seconds(xy: np.ndarray) -> float:
    """Wall time of scikit-learn DBSCAN over a frame's bird's-eye foreground (one thread)."""
    from sklearn.cluster import DBSCAN  # sklearn is a dev dependency, needed by this benchmark only

    t0 = time.perf_counter()
    DBSCAN(eps=DBSCAN_EPS, min_samples=DBSCAN_MIN_SAMPLES, n_jobs=1).fit(xy)
    return time.perf_counter() - t0


def evaluate_oneclick(scenes, segmenter="geometric", params: OneClickParams | None = None,
                      min_points: int = 20, dbscan: bool = True, details: bool = False) -> dict:
    """Run the one-click protocol over every frame of ``scenes``.

    ``segmenter``: a registered name or a Segmenter object (None: geometric). The click latency
    is one ``one_click`` call; the per-frame context (segmentation included) is timed apart as
    ``context_ms_p50``. An object whose simulated click finds no point, or whose click fails,
    scores IoU 0. Returns the benchmark keys of docs/architecture.md ("Evaluation protocol"); with
    ``details`` also ``clicks``, one record per scored object.
    """
    if segmenter is None or isinstance(segmenter, str):
        seg = get_segmenter(segmenter or "geometric")
    else:
        seg = segmenter
    seg_name = getattr(seg, "name", type(seg).__name__)
    prm = params or OneClickParams()
    ious, classes, click_s, context_s, dbscan_s, records = [], [], [], [], [], []
    failures = 0
    frames = 0
    for scene in scenes:
        for frame in scene.frames:
            labels = frame.labels
            points = frame.points
            frames += 1
            t0 = time.perf_counter()
            ctx = build_context(points, seg, prm)
            context_s.append(time.perf_counter() - t0)
            keep, inside = scored_objects(points, labels.boxes, labels.classes, min_points)
            if dbscan and ctx.fg_xyz.shape[0]:
                dbscan_s.append(dbscan_frame_seconds(ctx.fg_xyz[:, :2]))
            for m in keep:
                ref = labels.boxes[m]
                click = simulated_click(points, ref, inside[:, m])
                iou = 0.0
                result = None
                if click is not None:
                    t1 = time.perf_counter()
                    result = one_click(ctx, click, prm)
                    click_s.append(time.perf_counter() - t1)
                    if result.ok:
                        iou = float(bev_iou(result.box, ref))
                if result is None or not result.ok:
                    failures += 1
                ious.append(iou)
                classes.append(labels.classes[m])
                if details:
                    records.append({
                        "scene": scene.scene_id, "frame": frame.frame_id, "object": int(m),
                        "class": labels.classes[m], "iou": iou, "ref": ref.tolist(),
                        "box": None if result is None or result.box is None else result.box.tolist(),
                        "guess": None if result is None else result.class_name,
                        "reason": None if result is None else result.reason,
                        "range": float(np.hypot(ref[0], ref[1])),
                        "points": int(inside[:, m].sum()),
                        "diagnostics": None if result is None else result.diagnostics,
                    })
            frame.drop_points()
    out = summarize_ious(ious)
    click_p50 = percentile_ms(click_s, 50)
    dbscan_p50 = percentile_ms(dbscan_s, 50)
    out.update({
        "latency_ms_p50": click_p50,
        "latency_ms_p95": percentile_ms(click_s, 95),
        "context_ms_p50": percentile_ms(context_s, 50),
        "dbscan_latency_ms_p50": dbscan_p50,
        "speedup_vs_dbscan": dbscan_p50 / click_p50 if click_p50 > 0 and dbscan_s else 0.0,
        "segmenter": seg_name,
        "per_class": per_class_summary(ious, classes),
        "frames": frames,
        "failed_clicks": failures,
        "mode": prm.mode,
    })
    if details:
        out["clicks"] = records
    return out


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="a data folder (any supported layout)")
    parser.add_argument("--min-points", type=int, default=20,
                        help="score reference boxes with at least this many points (default 20)")
    parser.add_argument("--segmenter", default="geometric", help="segmenter name (default geometric)")
    parser.add_argument("--mode", default="grow", choices=["grow", "dbscan"],
                        help="one-click clustering: region growing (default) or local DBSCAN")
    parser.add_argument("--no-dbscan", action="store_true",
                        help="skip the whole-frame DBSCAN baseline timing")


def run(args) -> dict:
    scenes = load_dataset(args.data)
    out = evaluate_oneclick(scenes, args.segmenter, OneClickParams(mode=args.mode),
                            args.min_points, dbscan=not args.no_dbscan)
    out["data"] = str(args.data)
    return out
