"""``python -m sane.bench tracking --data DIR [--steps 5] [--start reference|oneclick]``: copy vs motion
model vs guided.

Protocol (docs/architecture.md, "Evaluation protocol"): for every reference track and frame t
with a reference box at t and t+1, the tracker gets the reference boxes of frames <= t (all tracks
of frame t together, so overlaps matter), the points of t+1 and the poses, and predicts t+1
(``iou_1``, ``recall_1``). Chained: from the reference at t it predicts t+1 ... t+K feeding its own
output back, with no correction (``iou_K``, ``recall_K``, K = --steps).

Details this module decides:
- Only frames that have a point cloud are used, and a step t -> t+1 only when both frame numbers
  are consecutive (KITTI tracking ships labels for frames whose points it does not ship).
- Every box with a track id in frame t is tracked (all classes); a track is scored at frame t+h
  when its reference class is Car, Van, Truck, Pedestrian or Cyclist and its reference box at t+h
  holds at least --min-points points (the shared protocol's rule).
- A chain from t runs as far as consecutive frames with points allow, at most K steps. It is
  scored at every horizon it reaches (``horizons``); ``iou_K``/``recall_K`` use only chains that
  reach t+K. Sequences shorter than K+1 frames thus add to ``horizons`` but not to ``iou_K``;
  ``chains_K`` says how many chains were scored at K.
- ``--start oneclick``: a chain starts from the one-click box (``sane.oneclick``, the geometric
  segmenter, at the protocol's simulated click on the reference box) of every track at frame t,
  with no history, as a worker's would; a track whose one-click fails scores IoU 0 wherever it is
  scored. ``oneclick_started`` / ``oneclick_tried`` count the starts.
- Histories: every earlier frame (with points) where the track has a reference box, with that
  frame's pose and time (``Frame.timestamp``, else frame number / 10 Hz).
- ``guided_ms_per_box``: wall time of the guided ``track_next_frame`` calls / boxes they carried.
- ``frame``: where the trackers worked: ``world`` (every scene has ego poses), ``sensor`` (none
  has: e.g. the aiMotive sample; the ego's motion shows as the objects'), or ``mixed``.
"""

from __future__ import annotations

import time

import numpy as np

from sane.boxes import points_in_boxes
from sane.errors import InputError
from sane.io import load_dataset
from sane.iou import bev_iou_paired
from sane.metrics import per_class_summary, simulated_click, summarize_ious
from sane.oneclick import build_context, one_click
from sane.scene import SCORED_CLASSES
from sane.tracking import METHODS, SENSOR, WORLD, Observation, TrackingParams, track_next_frame

_NO_BOX = np.array([1e6, 1e6, 0.0, 0.1, 0.1, 0.1, 0.0])  # far from everything: IoU 0
FRAME_PERIOD = 0.1  # s: KITTI's 10 Hz, used when frames carry no timestamps
STARTS = ("reference", "oneclick")


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="dataset folder (KITTI tracking layout)")
    parser.add_argument("--steps", type=int, default=5, help="chain length K (default 5)")
    parser.add_argument("--min-points", type=int, default=20, help="points a scored box needs")
    parser.add_argument(
        "--methods", default=",".join(METHODS), help="comma-separated subset of copy,motion,guided"
    )
    parser.add_argument(
        "--start", default="reference", choices=list(STARTS),
        help="what each chain starts from: the reference boxes and their history (default), or "
             "the one-click box at the chain's first frame with no history, as a worker's would",
    )


def _frame_time(frame) -> float:
    return float(frame.timestamp) if frame.timestamp is not None else frame.index * FRAME_PERIOD


def _frame_number(frame) -> int:
    """Readers number frames as the source does (KITTI frame number), so gaps show."""
    return int(frame.index)


class _SceneData:
    """Per frame: tracked boxes by track id, scored-ness at min_points, pose, time."""

    def __init__(self, scene, min_points: int):
        self.frames = [f for f in scene.frames if _has_points(f)]
        self.numbers = [_frame_number(f) for f in self.frames]
        self.tracks: list[dict[int, tuple[np.ndarray, str]]] = []
        self.scored: list[set[int]] = []
        for f in self.frames:
            lab = f.labels
            ids = np.asarray(lab.track_ids)
            boxes = {int(t): (lab.boxes[k], lab.classes[k]) for k, t in enumerate(ids) if t >= 0}
            self.tracks.append(boxes)
            self.scored.append(self._scored(f, boxes, min_points))

    @staticmethod
    def _scored(frame, boxes, min_points: int) -> set[int]:
        cand = [t for t, (_, cls) in boxes.items() if cls in SCORED_CLASSES]
        if not cand:
            return set()
        arr = np.array([boxes[t][0] for t in cand])
        counts = points_in_boxes(frame.points[:, :3], arr).sum(axis=0)
        return {t for t, c in zip(cand, counts) if c >= min_points}

    def consecutive(self, k: int) -> bool:
        return k + 1 < len(self.frames) and self.numbers[k + 1] == self.numbers[k] + 1

    def history(self, track_id: int, upto: int) -> list[Observation]:
        """Reference observations of a track in frames before ``upto`` (not including it)."""
        out = []
        for k in range(upto):
            if track_id in self.tracks[k]:
                f = self.frames[k]
                out.append(Observation(self.tracks[k][track_id][0], _frame_time(f), f.pose))
        return out


def _has_points(frame) -> bool:
    try:
        return frame.points.shape[0] > 0
    except (OSError, InputError):
        return False


def oneclick_starts(frame, boxes: dict) -> dict:
    """{track_id: one-click box} at ``frame`` for the reference boxes {track_id: (box, class)}:
    the protocol's simulated click on each, through ``sane.oneclick``; tracks whose click finds
    no point or whose one-click fails are left out."""
    points = frame.points
    ctx = None
    out = {}
    for i, (ref, _cls) in sorted(boxes.items()):
        click = simulated_click(points, ref)
        if click is None:
            continue
        ctx = ctx or build_context(points)
        res = one_click(ctx, click)
        if res.ok and res.box is not None and np.all(np.isfinite(res.box)):
            out[i] = np.asarray(res.box, dtype=np.float64)
    return out


def _run_chain(data: _SceneData, t: int, steps: int, method: str, params, timing: list, start=None):
    """Predicted boxes {h: {track_id: box}} of the chain started from the reference at frame t
    (with the tracks' reference history), or from ``start`` {track_id: box} with no history."""
    if start is None:
        ids = sorted(data.tracks[t])
        prev = np.array([data.tracks[t][i][0] for i in ids]).reshape(-1, 7)
        hist = [data.history(i, t) for i in ids]
    else:
        ids = sorted(start)
        prev = np.array([start[i] for i in ids]).reshape(-1, 7)
        hist = [[] for _ in ids]
    if not ids:
        return {}
    frame_prev = data.frames[t]
    out = {}
    k = t
    for h in range(1, steps + 1):
        if not data.consecutive(k):
            break
        nxt = data.frames[k + 1]
        start = time.perf_counter()
        pred = track_next_frame(
            prev, hist, nxt.points, frame_prev.pose, nxt.pose, params, method=method,
            time_prev=_frame_time(frame_prev), time_next=_frame_time(nxt),
            prev_std=None if h == 1 else params.proposal_std,  # frame t is the reference
        )
        if method == "guided":
            timing.append((time.perf_counter() - start, len(ids)))
        out[h] = dict(zip(ids, pred))
        for i, tr in enumerate(hist):  # no correction: the chain's own output is its history
            std = None if h == 1 else params.proposal_std  # frame t is the reference
            tr.append(Observation(prev[i], _frame_time(frame_prev), frame_prev.pose, std))
        prev, frame_prev, k = pred, nxt, k + 1
    return out


def run(args) -> dict:
    if getattr(args, "start", "reference") not in STARTS:
        raise InputError(f"--start must be one of {', '.join(STARTS)}, got {args.start!r}")
    args.start = getattr(args, "start", "reference")
    steps = int(args.steps)
    if steps < 1:
        raise InputError(f"--steps must be >= 1, got {steps}")
    methods = [m.strip() for m in str(args.methods).split(",") if m.strip()]
    if not methods or any(m not in METHODS for m in methods):
        raise InputError(f"--methods {args.methods!r}: expected some of {', '.join(METHODS)}")
    params = TrackingParams()
    scenes = load_dataset(args.data)
    ious = {m: {h: [] for h in range(1, steps + 1)} for m in methods}
    classes = {h: [] for h in range(1, steps + 1)}  # class of each scored pair, same order
    timing: list[tuple[float, int]] = []
    started = tried = 0
    for scene in scenes:
        data = _SceneData(scene, int(args.min_points))
        for t in range(len(data.frames)):
            if not data.consecutive(t) or not data.tracks[t]:
                continue
            refs = {}  # horizon -> {track id: reference box} of the tracks scored there
            for h in range(1, steps + 1):
                if t + h >= len(data.frames) or data.numbers[t + h] != data.numbers[t] + h:
                    break
                refs[h] = {i: data.tracks[t + h][i][0] for i in sorted(data.tracks[t])
                           if i in data.scored[t + h]}
                classes[h].extend(data.tracks[t + h][i][1] for i in refs[h])
            start = oneclick_starts(data.frames[t], data.tracks[t]) if args.start == "oneclick" else None
            if start is not None:
                started += len(start)
                tried += len(data.tracks[t])
            for m in methods:
                chain = _run_chain(data, t, steps, m, params, timing, start)
                for h, ref in refs.items():
                    if ref:
                        # a track whose one-click failed has no box to carry: IoU 0
                        a = np.array([chain[h].get(i, _NO_BOX) if h in chain else _NO_BOX for i in ref])
                        ious[m][h].extend(bev_iou_paired(a, np.array(list(ref.values()))))
        for f in data.frames:
            f.drop_points()

    posed = {bool(s.has_poses) for s in scenes}
    result = {"pairs": len(classes[1]), "steps": steps, "chains_K": len(classes[steps]),
              "start": args.start, "frame": "mixed" if len(posed) > 1 else (WORLD if posed == {True} else SENSOR),
              "methods": {}, "horizons": {}, "per_class_1": {}}
    if args.start == "oneclick":
        result["oneclick_started"] = started
        result["oneclick_tried"] = tried
    for m in methods:
        one, far = summarize_ious(ious[m][1]), summarize_ious(ious[m][steps])
        result["methods"][m] = {
            "iou_1": one["mean_iou"],
            "recall_1": one["recall_50"],
            f"iou_{steps}": far["mean_iou"],
            f"recall_{steps}": far["recall_50"],
            "std_1": one["std_iou"],
            "recall70_1": one["recall_70"],
        }
        result["horizons"][m] = {}
        for h, v in ious[m].items():
            sm = summarize_ious(v)
            result["horizons"][m][str(h)] = {"n": len(v), "iou": sm["mean_iou"],
                                             "recall": sm["recall_50"]}
        result["per_class_1"][m] = {
            cls: {"n": sc["objects"], "iou": sc["mean_iou"], "recall": sc["recall_50"]}
            for cls, sc in per_class_summary(ious[m][1], classes[1]).items()
        }
    sec = sum(s for s, _ in timing)
    boxes = sum(n for _, n in timing)
    result["guided_ms_per_box"] = 1000.0 * sec / boxes if boxes else 0.0
    return result
