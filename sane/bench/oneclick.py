"""``python -m sane.bench oneclick --data DIR``: one-click accuracy and latency on real frames.

Every frame of every scene of DIR: build the frame context once (timed apart), click every scored
object at the protocol's simulated click (``sane.metrics``), score the box by BEV IoU, and
time scikit-learn's DBSCAN (SAnE/Latte's eps=0.45, min_samples=30) on the bird's-eye foreground of
the whole frame: the per-click cost the paper replaced, measured in the same run on the same
points. ``evaluate_oneclick`` is reused by the segmentation benchmark with other segmenters.
The heading is scored too (``heading_within_30``, ``heading_flipped``): a BEV IoU does not see a
box turned by 180 degrees, a worker does. Several ``--data`` folders are also pooled.

The *ceiling* tells clustering losses from fitting losses: the same fit (``fit_cluster`` on the same
local ground, class guessed the same way) run on the reference box's own foreground points, a
perfect cluster (``ceiling_mean_iou``, ``ceiling_recall_50`` in ``per_class``). ``breakdown``
splits the objects by range band and by side (ahead of the sensor or behind it), each with the
one-click and ceiling figures and the cluster's quality against the reference's points
(``cluster_recall``: the share of the object's foreground points the cluster holds,
``cluster_precision``: the share of the cluster inside the box, grown by 0.3 m).
"""

from __future__ import annotations

import time

import numpy as np

from sane.boxes import points_in_box
from sane.io import load_dataset
from sane.iou import bev_iou
from sane.metrics import (
    class_group,
    per_class_summary,
    percentile_ms,
    range_band,
    scored_objects,
    simulated_click,
    summarize_ious,
)
from sane.oneclick import OneClickParams, build_context, one_click
from sane.oneclick.fit import fit_cluster
from sane.oneclick.localground import local_ground
from sane.segmentation.base import get_segmenter

DBSCAN_EPS = 0.45
DBSCAN_MIN_SAMPLES = 30


def dbscan_frame_seconds(xy: np.ndarray) -> float:
    """Wall time of scikit-learn DBSCAN over a frame's bird's-eye foreground (one thread)."""
    from sklearn.cluster import DBSCAN  # sklearn is a dev dependency, needed by this benchmark only

    t0 = time.perf_counter()
    DBSCAN(eps=DBSCAN_EPS, min_samples=DBSCAN_MIN_SAMPLES, n_jobs=1).fit(xy)
    return time.perf_counter() - t0


HEADING_TOL = np.deg2rad(30.0)  # a heading within this of the reference counts as right ...


def heading_errors(boxes, refs) -> np.ndarray:
    """Absolute heading error (radians, in [0, pi]) of each box against its reference; NaN where
    there is no box. The reference's yaw is a direction (KITTI ``ry`` tells the front), so a box
    turned by 180 degrees is off by pi."""
    out = np.full(len(refs), np.nan)
    for i, (box, ref) in enumerate(zip(boxes, refs)):
        if box is not None:
            d = (float(box[6]) - float(ref[6]) + np.pi) % (2.0 * np.pi) - np.pi
            out[i] = abs(d)
    return out


def heading_summary(errors) -> dict:
    """``heading_within_30``: share of the objects whose box heading lies within 30 degrees of the
    reference; ``heading_flipped``: share off by 180 +- 30 degrees (the front and back swapped).
    Over every scored object, as recall: a click that gave no box is neither."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return {"heading_within_30": 0.0, "heading_flipped": 0.0}
    ok = np.isfinite(e)
    return {"heading_within_30": float(np.mean(ok & (np.where(ok, e, np.inf) <= HEADING_TOL))),
            "heading_flipped": float(np.mean(ok & (np.where(ok, e, 0.0) >= np.pi - HEADING_TOL)))}


def _with_heading(per_class: dict, errors, classes) -> dict:
    """``per_class`` with the heading keys added to each entry (classes and the vehicle group)."""
    e = np.asarray(errors, dtype=np.float64)
    classes = list(classes)
    for name, row in per_class.items():
        if name == "vehicle":
            mask = [class_group(c) == "vehicle" for c in classes]
        else:
            mask = [c == name for c in classes]
        row.update(heading_summary(e[np.asarray(mask, dtype=bool)]))
    return per_class


CEILING_MIN_POINTS = 3  # fewer foreground points in the reference box: no ceiling fit (IoU 0)
PRECISION_MARGIN = 0.3  # metres around the reference box whose points still count as the object's
RANGE_BANDS = (20.0, 40.0, 60.0, 80.0)  # metres: 0-20, 20-40, 40-60, 60-80, 80+


def ceiling_fit(ctx, ref: np.ndarray, prm: OneClickParams) -> tuple[float, np.ndarray]:
    """(BEV IoU, fg indices) of the fit on the reference box's own foreground points: one-click's
    fit given a perfect cluster."""
    own = np.flatnonzero(points_in_box(ctx.fg_xyz, ref))
    if own.size < CEILING_MIN_POINTS:
        return 0.0, own
    xyz = ctx.fg_xyz[own]
    ground = local_ground(ctx.ground, xyz, prm)
    fit = fit_cluster(xyz, ground, prm, class_name=None, visibility=ctx.range_image)
    box = fit.box
    return (float(bev_iou(box, ref)) if np.all(np.isfinite(box)) else 0.0), own


def cluster_quality(ctx, result, ref: np.ndarray, own: np.ndarray) -> tuple[float, float]:
    """(recall, precision) of the click's cluster against the reference's foreground points."""
    if result is None or not result.ok or result.indices.size == 0:
        return 0.0, 0.0
    fg = np.flatnonzero(np.isin(ctx.fg_index, result.indices))
    recall = float(np.isin(own, fg).mean()) if own.size else 0.0
    near = points_in_box(ctx.fg_xyz[fg], ref, margin=PRECISION_MARGIN)
    return recall, float(near.mean()) if fg.size else 0.0


def breakdown(rows: list[dict]) -> dict:
    """{"range": {band: figures}, "side": {"ahead"|"behind": figures}} over ``rows`` (one per scored
    object: iou, ceiling, recall, precision, range, x, class); vehicles and each other class apart."""
    def figures(sel):
        iou = np.array([r["iou"] for r in sel])
        ceil = np.array([r["ceiling"] for r in sel])
        return {"objects": len(sel), **{k: round(v, 4) for k, v in summarize_ious(iou).items() if k != "objects"},
                "ceiling_mean_iou": round(float(ceil[ceil > 0].mean()) if np.any(ceil > 0) else 0.0, 4),
                "ceiling_recall_50": round(float(np.mean(ceil >= 0.5)), 4),
                "cluster_recall": round(float(np.mean([r["recall"] for r in sel])), 4),
                "cluster_precision": round(float(np.mean([r["precision"] for r in sel])), 4)}
    out = {}
    for group in sorted({class_group(r["class"]) for r in rows}):
        mine = [r for r in rows if class_group(r["class"]) == group]
        by_range = {}
        for name in dict.fromkeys(range_band(r, RANGE_BANDS) for r in (0.0, *RANGE_BANDS)):
            sel = [r for r in mine if range_band(r["range"], RANGE_BANDS) == name]
            if sel:
                by_range[name] = figures(sel)
        sides = {side: figures(sel) for side, sel in
                 (("ahead", [r for r in mine if r["x"] >= 0]), ("behind", [r for r in mine if r["x"] < 0])) if sel}
        out[group] = {"range": by_range, "side": sides}
    return out


def _with_ceiling(per_class: dict, ceilings, classes) -> dict:
    """``per_class`` with ``ceiling_mean_iou`` and ``ceiling_recall_50`` added to each entry."""
    c = np.asarray(ceilings, dtype=np.float64)
    classes = list(classes)
    for name, row in per_class.items():
        mask = np.array([(class_group(k) == "vehicle") if name == "vehicle" else (k == name) for k in classes])
        s = summarize_ious(c[mask])
        row["ceiling_mean_iou"], row["ceiling_recall_50"] = s["mean_iou"], s["recall_50"]
    return per_class


def evaluate_oneclick(scenes, segmenter="geometric", params: OneClickParams | None = None,
                      min_points: int = 20, dbscan: bool = True, details: bool = False,
                      class_hint: bool = False, raw: bool = False) -> dict:
    """Run the one-click protocol over every frame of ``scenes``.

    ``segmenter``: a registered name or a Segmenter object (None: geometric). The click latency
    is one ``one_click`` call; the per-frame context (segmentation included) is timed apart as
    ``context_ms_p50``. An object whose simulated click finds no point, or whose click fails,
    scores IoU 0. Returns the benchmark keys of docs/architecture.md ("Evaluation protocol"); with
    ``details`` also ``clicks``, one record per scored object. ``class_hint``: each click is told
    the reference's class, as a tool would whose annotator picks the class before clicking (off:
    the protocol, the class is guessed). ``raw``: also ``_raw`` (per-object IoU, class, heading
    error and click seconds), for pooling several folders.
    """
    if segmenter is None or isinstance(segmenter, str):
        seg = get_segmenter(segmenter or "geometric")
    else:
        seg = segmenter
    seg_name = getattr(seg, "name", type(seg).__name__)
    prm = params or OneClickParams()
    ious, classes, click_s, context_s, dbscan_s, records = [], [], [], [], [], []
    boxes, refs, ceilings, rows = [], [], [], []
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
                    hint = labels.classes[m] if class_hint else None
                    result = one_click(ctx, click, prm, class_name=hint)
                    click_s.append(time.perf_counter() - t1)
                    if result.ok:
                        iou = float(bev_iou(result.box, ref))
                if result is None or not result.ok:
                    failures += 1
                ceiling, own = ceiling_fit(ctx, ref, prm) if ctx.tree is not None else (0.0, np.zeros(0, int))
                recall, precision = cluster_quality(ctx, result, ref, own)
                ceilings.append(ceiling)
                rows.append({"iou": iou, "ceiling": ceiling, "recall": recall, "precision": precision,
                             "range": float(np.hypot(ref[0], ref[1])), "x": float(ref[0]), "class": labels.classes[m]})
                ious.append(iou)
                classes.append(labels.classes[m])
                boxes.append(result.box if result is not None and result.ok else None)
                refs.append(ref)
                if details:
                    records.append({
                        "scene": scene.scene_id, "frame": frame.frame_id, "object": int(m),
                        "class": labels.classes[m], "iou": iou, "ref": ref.tolist(),
                        "box": None if result is None or result.box is None else result.box.tolist(),
                        "guess": None if result is None else result.class_name,
                        "reason": None if result is None else result.reason,
                        "range": float(np.hypot(ref[0], ref[1])),
                        "points": int(inside[:, m].sum()),
                        "ceiling_iou": ceiling, "cluster_recall": recall, "cluster_precision": precision,
                        "diagnostics": None if result is None else result.diagnostics,
                    })
            frame.drop_points()
    out = summarize_ious(ious)
    yaw_err = heading_errors(boxes, refs)
    out.update(heading_summary(yaw_err))
    click_p50 = percentile_ms(click_s, 50)
    dbscan_p50 = percentile_ms(dbscan_s, 50)
    out.update({
        "latency_ms_p50": click_p50,
        "latency_ms_p95": percentile_ms(click_s, 95),
        "context_ms_p50": percentile_ms(context_s, 50),
        "dbscan_latency_ms_p50": dbscan_p50,
        "speedup_vs_dbscan": dbscan_p50 / click_p50 if click_p50 > 0 and dbscan_s else 0.0,
        "segmenter": seg_name,
        "per_class": _with_ceiling(_with_heading(per_class_summary(ious, classes), yaw_err, classes),
                                   ceilings, classes),
        "frames": frames,
        "failed_clicks": failures,
        "mode": prm.mode,
        "ceiling_mean_iou": summarize_ious(ceilings)["mean_iou"],
        "ceiling_recall_50": summarize_ious(ceilings)["recall_50"],
        "breakdown": breakdown(rows),
    })
    if class_hint:
        out["class_hint"] = True
    if details:
        for rec, err in zip(records, yaw_err):
            rec["heading_error_deg"] = None if not np.isfinite(err) else float(np.rad2deg(err))
        out["clicks"] = records
    if raw:
        out["_raw"] = {"ious": list(ious), "classes": list(classes), "heading_errors": yaw_err.tolist(),
                       "click_s": list(click_s), "ceilings": list(ceilings), "rows": rows}
    return out


def pooled_summary(runs: list[dict]) -> dict:
    """The accuracy and heading keys, and the click latency, over the objects of several runs
    (each from ``evaluate_oneclick(..., raw=True)``) taken together."""
    ious = [v for r in runs for v in r["_raw"]["ious"]]
    classes = [c for r in runs for c in r["_raw"]["classes"]]
    errors = np.array([v for r in runs for v in r["_raw"]["heading_errors"]], dtype=np.float64)
    click_s = [v for r in runs for v in r["_raw"]["click_s"]]
    ceilings = [v for r in runs for v in r["_raw"]["ceilings"]]
    out = summarize_ious(ious)
    out.update(heading_summary(errors))
    out.update({
        "latency_ms_p50": percentile_ms(click_s, 50),
        "latency_ms_p95": percentile_ms(click_s, 95),
        "per_class": _with_ceiling(_with_heading(per_class_summary(ious, classes), errors, classes), ceilings, classes),
        "ceiling_mean_iou": summarize_ious(ceilings)["mean_iou"],
        "ceiling_recall_50": summarize_ious(ceilings)["recall_50"],
        "breakdown": breakdown([row for r in runs for row in r["_raw"]["rows"]]),
        "frames": sum(r["frames"] for r in runs),
        "failed_clicks": sum(r["failed_clicks"] for r in runs),
    })
    return out


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, nargs="+", action="extend",
                        help="a data folder (any supported layout), repeatable (``--data A --data B``) or several "
                             "after one flag; with several, the output adds "
                             "``folders`` (each folder's result) and ``pooled`` (all objects together)")
    parser.add_argument("--min-points", type=int, default=20,
                        help="score reference boxes with at least this many points (default 20)")
    parser.add_argument("--segmenter", default="geometric", help="segmenter name (default geometric)")
    parser.add_argument("--mode", default="grow", choices=["grow", "dbscan"],
                        help="one-click clustering: region growing (default) or local DBSCAN")
    parser.add_argument("--no-dbscan", action="store_true",
                        help="skip the whole-frame DBSCAN baseline timing")
    parser.add_argument("--class-hint", action="store_true",
                        help="tell each click the reference's class (a tool whose annotator picks the "
                             "class first); default: the class is guessed, as the protocol says")


def run(args) -> dict:
    folders = [args.data] if isinstance(args.data, str) else list(args.data)
    runs = []
    for folder in folders:
        out = evaluate_oneclick(load_dataset(folder), args.segmenter, OneClickParams(mode=args.mode),
                                args.min_points, dbscan=not args.no_dbscan,
                                class_hint=getattr(args, "class_hint", False), raw=len(folders) > 1)
        out["data"] = str(folder)
        runs.append(out)
    if len(runs) == 1:
        return runs[0]
    pooled = pooled_summary(runs)
    for r in runs:
        r.pop("_raw")
    # the top level keeps the single-folder shape, its numbers those of every object together
    top = dict(runs[0])
    top.update(pooled)
    for key in ("context_ms_p50", "dbscan_latency_ms_p50"):
        top[key] = float(np.median([r[key] for r in runs]))
    p50 = top["latency_ms_p50"]
    top["speedup_vs_dbscan"] = top["dbscan_latency_ms_p50"] / p50 if p50 > 0 and top["dbscan_latency_ms_p50"] else 0.0
    top["data"] = [str(f) for f in folders]
    top["pooled"] = pooled
    top["folders"] = {str(f): r for f, r in zip(folders, runs)}
    return top
