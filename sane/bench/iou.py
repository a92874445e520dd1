"""``python -m sane.bench iou``: our vectorised BEV IoU matrix against shapely 2 on a driving scene.

Boxes are drawn like a street scene (cars, pedestrians, cyclists, trucks over 80 m x 80 m, any
heading); half of B are perturbed copies of A's boxes (as an annotation and its reference would
be), so a fair share of pairs really overlap instead of the matrix being trivially empty. Shapely
is timed in two ways, both from the same (M, 7) boxes to the same (M, K) matrix, and its faster
one is the baseline: the brute-force vectorised call on every pair
(``shapely.intersection(pa[:, None], pb[None, :])``) and an STRtree query (envelope candidates)
followed by the vectorised intersection of the candidate pairs only.
"""

from __future__ import annotations

import os
import time

import numpy as np

from sane.boxes import bev_corners, wrap_yaw
from sane.iou import bev_iou_matrix

# class: (share, mean l, w, h, relative size spread)
_CLASSES = {
    "Car": (0.65, 4.2, 1.8, 1.6, 0.08),
    "Pedestrian": (0.15, 0.8, 0.6, 1.75, 0.15),
    "Cyclist": (0.08, 1.8, 0.6, 1.7, 0.10),
    "Truck": (0.12, 9.0, 2.5, 3.2, 0.25),
}


def add_arguments(parser) -> None:
    parser.add_argument("--pairs-side", type=int, default=1000, help="M = K boxes per side")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    parser.add_argument(
        "--copy-share", type=float, default=0.5, help="share of B drawn as perturbed copies of A"
    )


def scene_boxes(rng: np.random.Generator, n: int, extent: float = 80.0) -> np.ndarray:
    """n random boxes of realistic classes and sizes spread over an extent x extent scene."""
    names = list(_CLASSES)
    shares = np.array([_CLASSES[c][0] for c in names])
    cls = rng.choice(len(names), size=n, p=shares / shares.sum())
    spec = np.array([_CLASSES[c][1:] for c in names])[cls]
    size = spec[:, :3] * np.clip(1.0 + spec[:, 3:4] * rng.standard_normal((n, 3)), 0.5, 1.6)
    out = np.empty((n, 7))
    out[:, 0] = rng.uniform(0.0, extent, n)
    out[:, 1] = rng.uniform(-extent / 2, extent / 2, n)
    out[:, 3:6] = size
    out[:, 2] = -1.73 + size[:, 2] / 2.0 + rng.normal(0.0, 0.05, n)
    out[:, 6] = rng.uniform(-np.pi, np.pi, n)
    return out


def perturbed(rng: np.random.Generator, boxes: np.ndarray) -> np.ndarray:
    """Noisy copies, as a second annotator would draw them (sometimes heading flipped by pi)."""
    b = boxes.copy()
    n = b.shape[0]
    b[:, 0:2] += rng.normal(0.0, 0.4, (n, 2))
    b[:, 3:6] *= np.clip(1.0 + rng.normal(0.0, 0.08, (n, 3)), 0.5, 1.5)
    flip = rng.random(n) < 0.1
    b[:, 6] = wrap_yaw(b[:, 6] + rng.normal(0.0, 0.15, n) + np.where(flip, np.pi, 0.0))
    return b


def _best_of(fn, repeats: int):
    best, result = float("inf"), None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def _shapely_brute(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import shapely  # shapely is a dev dependency (the IoU benchmark's reference)

    pa, pb = shapely.polygons(bev_corners(a)), shapely.polygons(bev_corners(b))
    inter = shapely.area(shapely.intersection(pa[:, None], pb[None, :]))
    union = shapely.area(pa)[:, None] + shapely.area(pb)[None, :] - inter
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=(inter > 0) & (union > 0))
    return out


def _shapely_strtree(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import shapely  # shapely is a dev dependency (the IoU benchmark's reference)

    pa, pb = shapely.polygons(bev_corners(a)), shapely.polygons(bev_corners(b))
    i, j = shapely.STRtree(pb).query(pa)  # envelope candidates: (A index, B index)
    inter = shapely.area(shapely.intersection(pa[i], pb[j]))
    union = shapely.area(pa)[i] + shapely.area(pb)[j] - inter
    iou = np.zeros_like(inter)
    np.divide(inter, union, out=iou, where=(inter > 0) & (union > 0))
    out = np.zeros((a.shape[0], b.shape[0]))
    out[i, j] = iou
    return out


def run(args) -> dict:
    import shapely  # shapely is a dev dependency (the IoU benchmark's reference)

    rng = np.random.default_rng(args.seed)
    n = int(args.pairs_side)
    a = scene_boxes(rng, n)
    b = scene_boxes(rng, n)
    copies = int(round(np.clip(args.copy_share, 0.0, 1.0) * n))
    b[:copies] = perturbed(rng, a[:copies])
    b = b[rng.permutation(n)]

    ours_s, ours = _best_of(lambda: bev_iou_matrix(a, b), args.repeats)
    brute_s, ref = _best_of(lambda: _shapely_brute(a, b), args.repeats)
    tree_s, ref_tree = _best_of(lambda: _shapely_strtree(a, b), args.repeats)
    shapely_s = min(brute_s, tree_s)
    return {
        "pairs": n * n,
        "vectorized_s": round(ours_s, 6),
        "shapely_s": round(shapely_s, 6),
        "speedup": round(shapely_s / ours_s, 2),
        "max_abs_diff": float(max(np.abs(ours - ref).max(), np.abs(ours - ref_tree).max()))
        if n
        else 0.0,
        "overlapping_pairs": int(np.count_nonzero(ref > 0)),
        "shapely_method": "strtree" if tree_s <= brute_s else "brute",
        "shapely_brute_s": round(brute_s, 6),
        "shapely_strtree_s": round(tree_s, 6),
        "speedup_vs_brute": round(brute_s / ours_s, 2),
        "copies_of_a_in_b": copies,
        "seed": args.seed,
        "repeats": args.repeats,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "shapely_version": shapely.__version__,
        "numpy_version": np.__version__,
    }
