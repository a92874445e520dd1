"""Does the re-fit (``G``) keep boxes at least as good as they were? A check on real frames.

For every scored object of every frame of the ``--data`` folders (the benchmarks' protocol:
Car, Van, Truck, Pedestrian, Cyclist with at least 20 points), the reference box is perturbed
``--per-object`` times (centre moved along and across the heading, size scaled by 0.85-1.2, height
offset, heading turned; seeded), and the object's one-click box (the protocol's simulated click) is
taken too, as a worker's accepted proposal would be. Each start box is re-fitted as the platform
does (``fit_box_to_points`` on the frame's one-click context) and through ``refit_keep_better``.
Prints one JSON object: per start kind (``perturbed``, ``oneclick``) and group (``vehicle``,
``Pedestrian``, ``Cyclist``), the mean BEV IoU to the reference of the start box, the bare re-fit
and the kept box, and how often the re-fit was kept.

    python scripts/refit_check.py --data ../shared/data/kitti/object --data ../shared/data/kitti/object_extra \
        --data ../shared/data/nuscenes --data ../shared/data/aimotive/highway_night
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sane.io import load_dataset  # noqa: E402
from sane.iou import bev_iou  # noqa: E402
from sane.metrics import class_group, scored_objects, simulated_click  # noqa: E402
from sane.oneclick import OneClickParams, build_context, fit_box_to_points, one_click, refit_keep_better  # noqa: E402
from sane.segmentation.base import get_segmenter  # noqa: E402


def perturb(ref: np.ndarray, cls: str, rng: np.random.Generator) -> np.ndarray:
    """A box a worker might have left: moved (sigma 0.25 m, a person 0.12 m), scaled, turned."""
    b = ref.copy()
    c, s = np.cos(ref[6]), np.sin(ref[6])
    along, across = rng.normal(0.0, 0.12 if cls == "Pedestrian" else 0.25, 2)
    b[0] += along * c - across * s
    b[1] += along * s + across * c
    b[3:5] *= rng.uniform(0.85, 1.2, 2)
    b[5] *= rng.uniform(0.85, 1.2)
    b[2] += rng.normal(0.0, 0.1)
    b[6] += rng.normal(0.0, np.deg2rad(8.0))
    return b


def run(folders, per_object: int = 4, seed: int = 0, min_points: int = 20) -> dict:
    rng = np.random.default_rng(seed)
    seg, prm = get_segmenter("geometric"), OneClickParams()
    rows = []  # (kind, group, iou start, iou refit, iou kept, kept)
    for folder in folders:
        for scene in load_dataset(folder):
            for frame in scene.frames:
                pts, labels = frame.points, frame.labels
                ctx = build_context(pts, seg, prm)
                keep, inside = scored_objects(pts, labels.boxes, labels.classes, min_points)
                for m in keep:
                    ref, cls = labels.boxes[m], labels.classes[m]
                    starts = [("perturbed", perturb(ref, cls, rng)) for _ in range(per_object)]
                    click = simulated_click(pts, ref, inside[:, m])
                    res = one_click(ctx, click, prm) if click is not None else None
                    if res is not None and res.ok:
                        starts.append(("oneclick", np.asarray(res.box, dtype=np.float64)))
                    for kind, box in starts:
                        bare = fit_box_to_points(ctx.points[:, :3], hint_box=box, ground=ctx.ground, class_name=cls,
                                                 params=prm, visibility=ctx.range_image)
                        kept = refit_keep_better(ctx.points[:, :3], box, ctx.ground, cls, prm,
                                                 visibility=ctx.range_image)
                        group = "vehicle" if class_group(cls) == "vehicle" else cls
                        rows.append((kind, group, bev_iou(box, ref), bev_iou(bare, ref), bev_iou(kept.box, ref),
                                     kept.kept == "refit"))
                frame.drop_points()
    out = {"folders": [str(f) for f in folders], "per_object": per_object, "seed": seed, "starts": {}}
    for kind in ("perturbed", "oneclick"):
        for group in ("vehicle", "Pedestrian", "Cyclist"):
            sel = [r for r in rows if r[0] == kind and r[1] == group]
            if not sel:
                continue
            a = np.array([r[2:5] for r in sel], dtype=np.float64)
            out["starts"].setdefault(kind, {})[group] = {
                "n": len(sel), "iou_start": round(float(a[:, 0].mean()), 4),
                "iou_refit": round(float(a[:, 1].mean()), 4), "iou_kept": round(float(a[:, 2].mean()), 4),
                "refit_kept_share": round(float(np.mean([r[5] for r in sel])), 3),
                "kept_worse_by_0.05": int(np.sum(a[:, 2] < a[:, 0] - 0.05))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", action="append", required=True, help="a data folder (repeatable)")
    ap.add_argument("--per-object", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(json.dumps(run(args.data, args.per_object, args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
