"""``python -m sane.bench interpolation --data DIR [--every 2,5,10]``: keyframe interpolation.

Protocol: in every scene, the reference boxes of every k-th frame (frames with points, numbered
consecutively, starting at the scene's first such frame) are the keyframes a worker fixed; for
every pair of neighbouring keyframes a, b = a + k, the tracks that have a reference box at both
are filled in the frames between (``sane.tracking.interpolate.interpolate_boxes``, all the pair's
tracks together so they keep apart), and each filled box is scored by BEV IoU against the
reference where its track is scored there (the shared protocol's classes and ``--min-points``).
Per k: ``n`` (filled boxes scored), ``mean_iou`` (over IoU > 0, the paper's rule), ``recall_50``,
``recall_70``, and the same for the motion path alone (``path_mean_iou``, ``path_recall_50``:
interpolation in the world frame without the guided search). ``ms_per_box``: time of the filled
boxes with the search.
"""

from __future__ import annotations

import time

import numpy as np

from sane.bench.tracking import _frame_time, _SceneData
from sane.errors import InputError
from sane.io import load_dataset
from sane.iou import bev_iou_paired
from sane.metrics import summarize_ious
from sane.tracking import TrackingParams
from sane.tracking.interpolate import interpolate_boxes


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="dataset folder (KITTI tracking layout)")
    parser.add_argument("--every", default="2,5,10", help="keyframe spacings k, comma-separated")
    parser.add_argument("--min-points", type=int, default=20, help="points a scored box needs")


def _spacings(text: str) -> list[int]:
    try:
        ks = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--every {text!r}: expected integers like 2,5,10") from None
    if not ks or any(k < 2 for k in ks):
        raise InputError(f"--every {text!r}: every spacing must be >= 2 (a frame between keyframes)")
    return ks


def _pairs(data: _SceneData, k: int):
    """(a, b) frame positions of neighbouring keyframes k apart with every frame between."""
    n = len(data.frames)
    for a in range(0, n - k, k):
        b = a + k
        if data.numbers[b] == data.numbers[a] + k:
            yield a, b


def run(args) -> dict:
    ks = _spacings(args.every)
    params = TrackingParams()
    scenes = load_dataset(args.data)
    ious = {k: [] for k in ks}
    path_ious = {k: [] for k in ks}
    seconds, boxes_timed = 0.0, 0
    for scene in scenes:
        data = _SceneData(scene, int(args.min_points))
        for k in ks:
            for a, b in _pairs(data, k):
                ids = sorted(set(data.tracks[a]) & set(data.tracks[b]))
                if not ids:
                    continue
                box_a = np.array([data.tracks[a][i][0] for i in ids])
                box_b = np.array([data.tracks[b][i][0] for i in ids])
                frames = data.frames[a:b + 1]
                poses = [f.pose for f in frames]
                times = [_frame_time(f) for f in frames]
                points = [f.points for f in frames[1:-1]]
                t0 = time.perf_counter()
                res = interpolate_boxes(box_a, box_b, poses, times, points, params,
                                        keyframe_points=(frames[0].points, frames[-1].points))
                seconds += time.perf_counter() - t0
                boxes_timed += len(ids) * (b - a - 1)
                for h in range(1, b - a):
                    scored = [j for j, i in enumerate(ids)
                              if i in data.scored[a + h] and i in data.tracks[a + h]]
                    if not scored:
                        continue
                    ref = np.array([data.tracks[a + h][ids[j]][0] for j in scored])
                    ious[k].extend(bev_iou_paired(res.boxes[h, scored], ref))
                    path_ious[k].extend(bev_iou_paired(res.path[h, scored], ref))
        for f in data.frames:
            f.drop_points()
    out = {"every": ks, "k": {}, "ms_per_box": 1000.0 * seconds / boxes_timed if boxes_timed else 0.0}
    for k in ks:
        sm, sp = summarize_ious(ious[k]), summarize_ious(path_ious[k])
        out["k"][str(k)] = {
            "n": len(ious[k]), "mean_iou": sm["mean_iou"], "recall_50": sm["recall_50"],
            "recall_70": sm["recall_70"], "std_iou": sm["std_iou"],
            "path_mean_iou": sp["mean_iou"], "path_recall_50": sp["recall_50"],
        }
    out["data"] = str(args.data)
    return out
