"""``python -m sane.bench autolabel --data DIR``: how good are whole sequences pre-labelled as tracks?

Every scene of DIR runs through the offboard pipeline (``sane.autolabel.autolabel_scene``: detect
each frame, link, refine each track); a scene with no poses, no times and no track ids (KITTI
object's unrelated frames) is run frame by frame. Judged against the reference boxes:

- ``ap_50``, ``ap_70``: BEV average precision of the refined boxes ranked by their track's
  confidence, over every frame (greedy matching by confidence, each reference once; a box on a
  reference the protocol does not score, under ``--min-points`` points or of another class, counts
  neither way), overall (class-agnostic) and in ``per_class`` (each class, and ``vehicle`` for
  Car, Van and Truck together); ``proposals_ap_50`` / ``proposals_ap_70`` the same for the
  per-frame detections alone, before linking and refining;
- ``mean_iou``, ``recall_50``, ``recall_70``: each scored reference's best BEV IoU with a refined box
  of its frame;
- ``heading_within_30``: vehicles with a box of IoU >= 0.5 whose heading is within 30 degrees
  (the front counts); ``heading_within_30_moving`` the same for the reference tracks that move
  (2 m or more in the world; None where a scene has no poses: nothing tells a car moving with the
  ego from a parked one there);
- ``id_switches`` (a reference track matched by another refined track than at its last match) and
  ``fragments`` (a reference track matched again after frames unmatched), ``tracks`` (refined),
  ``reference_tracks``;
- ``seconds_per_frame``: the pipeline's own time (detection, linking, refinement), data loading apart.

Only what KITTI labels is judged where a frame has a camera calibration (the centre in camera 2's
image, outside DontCare regions), as ``sane.bench.proposals`` does.
"""

from __future__ import annotations

import numpy as np

from sane.autolabel import autolabel_scene
from sane.bench.oneclick import HEADING_TOL
from sane.bench.proposals import evaluable
from sane.boxes import transform_boxes
from sane.errors import InputError
from sane.io import load_dataset
from sane.iou import bev_iou_matrix
from sane.metrics import class_group, scored_objects

MATCH_IOU = 0.5  # a refined box on a reference for recall, heading and identity
MOVING_MIN_DISPLACEMENT = 2.0  # m, a reference track that moves (world frame)


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="a labelled data folder of sequences (any supported layout)")
    parser.add_argument("--min-points", type=int, default=20, help="points a scored reference needs (default 20)")
    parser.add_argument("--frames", type=int, default=0, help="at most this many frames per scene (0: all)")


def is_sequence(scene) -> bool:
    """Frames in time order of one place: poses or times, or labels that carry track ids."""
    if len(scene.frames) < 2:
        return False
    if any(f.pose is not None or f.timestamp is not None for f in scene.frames):
        return True
    return any(len(f.labels.track_ids) and (np.asarray(f.labels.track_ids) >= 0).any() for f in scene.frames)


def detection_ap(scores: np.ndarray, outcome: np.ndarray, n_refs: int) -> float:
    """Non-interpolated AP: the precision at each true detection, ranked by score, summed over the
    references (a missed reference adds nothing). outcome: 1 true, 0 false, -1 ignored."""
    if n_refs == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    o = np.asarray(outcome)[order]
    o = o[o >= 0]
    if o.size == 0:
        return 0.0
    tp = np.cumsum(o == 1)
    precision = tp / np.arange(1, o.size + 1)
    return float(precision[o == 1].sum() / n_refs)


def _match(boxes, scores, refs, scored, ignore, threshold: float) -> np.ndarray:
    """Outcome per box (1 true, 0 false, -1 ignored) of one frame, greedy by score."""
    out = np.zeros(len(boxes), dtype=np.int64)
    if not len(boxes):
        return out
    iou = bev_iou_matrix(boxes, refs) if len(refs) else np.zeros((len(boxes), 0))
    taken = np.zeros(len(refs), dtype=bool)
    for i in np.argsort(-scores, kind="stable"):
        cand = np.flatnonzero(scored & ~taken & (iou[i] >= threshold)) if iou.shape[1] else np.zeros(0, int)
        if cand.size:
            j = cand[np.argmax(iou[i, cand])]
            taken[j] = True
            out[i] = 1
        elif iou.shape[1] and (iou[i, ignore] >= threshold).any():
            out[i] = -1
    return out


class _Tally:
    """Detections' outcomes and scores per group ("all", each class, "vehicle"), per threshold."""

    def __init__(self):
        self.scores: dict[tuple, list] = {}
        self.outcomes: dict[tuple, list] = {}
        self.refs: dict[str, int] = {}

    def add_frame(self, boxes, classes, scores, refs, ref_classes, scored_mask, judged):
        boxes, scores = boxes[judged], scores[judged]
        classes = [c for c, j in zip(classes, judged) if j]
        groups = {"all": (np.ones(len(boxes), bool), np.ones(len(refs), bool))}
        for name in sorted({*ref_classes, *classes}):
            groups[name] = (np.array([c == name for c in classes], bool),
                            np.array([c == name for c in ref_classes], bool))
        groups["vehicle"] = (np.array([class_group(c) == "vehicle" for c in classes], bool),
                             np.array([class_group(c) == "vehicle" for c in ref_classes], bool))
        for name, (mine, theirs) in groups.items():
            scored = scored_mask & theirs
            self.refs[name] = self.refs.get(name, 0) + int(scored.sum())
            for thr in (0.5, 0.7):
                o = _match(boxes[mine], scores[mine], refs, scored, ~scored, thr)
                self.scores.setdefault((name, thr), []).append(scores[mine])
                self.outcomes.setdefault((name, thr), []).append(o)

    def ap(self, name: str, thr: float) -> float:
        if (name, thr) not in self.scores:
            return 0.0
        return round(detection_ap(np.concatenate(self.scores[(name, thr)]), np.concatenate(self.outcomes[(name, thr)]),
                                  self.refs.get(name, 0)), 4)


def _ref_moving(scene) -> dict:
    """Reference track id -> whether it moves 2 m or more in the world (None: no poses)."""
    if not scene.has_poses:
        return {}
    where: dict[int, list] = {}
    for f in scene.frames:
        lab = f.labels
        if not len(lab):
            continue
        world = transform_boxes(lab.boxes, f.pose)
        for tid, box in zip(np.asarray(lab.track_ids).reshape(-1), world):
            if tid >= 0:
                where.setdefault(int(tid), []).append(box[:2])
    return {k: bool(np.hypot(*(v[-1] - v[0])) >= MOVING_MIN_DISPLACEMENT) for k, v in where.items()}


def evaluate(scenes, min_points: int = 20, max_frames: int = 0) -> dict:
    refined, raw = _Tally(), _Tally()
    ious, headings, headings_moving, classes_seen = [], [], [], []
    any_sensor_frame = False
    frames = objects = n_tracks = switches = fragments = 0
    seconds = 0.0
    ref_tracks: set = set()
    for si, scene in enumerate(scenes):
        all_frames = [f for f in scene.frames]
        if max_frames:
            all_frames = all_frames[:max_frames]
        groups = [all_frames] if is_sequence(scene) else [[f] for f in all_frames]
        moving = _ref_moving(scene)
        for group in groups:
            pts = [f.points for f in group]
            labels = autolabel_scene(pts, [f.pose for f in group],
                                     [f.timestamp for f in group] if all(f.timestamp is not None for f in group)
                                     else None)
            any_sensor_frame |= labels.frame != "world"
            seconds += labels.seconds
            n_tracks += len(labels.tracks)
            last_match: dict[int, int] = {}
            gap_open: dict[int, bool] = {}
            for k, f in enumerate(group):
                frames += 1
                lab = f.labels
                ref_idx = [m for m, c in enumerate(lab.classes) if c != "DontCare"]
                refs = np.asarray(lab.boxes, dtype=np.float64).reshape(-1, 7)[ref_idx]
                ref_cls = [lab.classes[m] for m in ref_idx]
                ref_tid = (np.asarray(lab.track_ids).reshape(-1)[ref_idx] if len(lab.track_ids)
                           else np.full(len(ref_idx), -1))
                keep, _ = scored_objects(pts[k], lab.boxes, lab.classes, min_points)
                scored = np.isin(np.array(ref_idx, dtype=np.int64), keep)
                boxes, cls, conf, tids = labels.frame_boxes(k)
                counts = np.zeros(len(boxes), dtype=np.int64)  # every refined box is a label: no point floor
                judged = evaluable(f, boxes, counts, 0)
                refined.add_frame(boxes, cls, conf, refs, ref_cls, scored, judged)
                d = labels.detections[k]
                raw.add_frame(d.boxes, d.classes, d.scores, refs, ref_cls, scored, evaluable(f, d.boxes, d.counts, 0))
                iou = bev_iou_matrix(refs, boxes) if len(refs) and len(boxes) else np.zeros((len(refs), len(boxes)))
                best = iou.max(axis=1) if iou.shape[1] else np.zeros(len(refs))
                arg = iou.argmax(axis=1) if iou.shape[1] else np.zeros(len(refs), dtype=np.int64)
                for j in np.flatnonzero(scored):
                    objects += 1
                    ious.append(float(best[j]))
                    classes_seen.append(ref_cls[j])
                    matched = best[j] >= MATCH_IOU
                    if class_group(ref_cls[j]) == "vehicle" and matched:
                        e = abs((boxes[arg[j], 6] - refs[j, 6] + np.pi) % (2 * np.pi) - np.pi)
                        headings.append(e <= HEADING_TOL)
                        if moving.get(int(ref_tid[j])):
                            headings_moving.append(e <= HEADING_TOL)
                    tid = int(ref_tid[j])
                    if tid < 0:
                        continue
                    key = (si, id(group), tid)
                    ref_tracks.add(key)
                    if matched:
                        mine = int(tids[arg[j]])
                        if key in last_match and last_match[key] != mine:
                            switches += 1
                        if gap_open.get(key):
                            fragments += 1
                        last_match[key], gap_open[key] = mine, False
                    elif key in last_match:
                        gap_open[key] = True
            for f in group:
                f.drop_points()
    ious_a = np.asarray(ious, dtype=np.float64)
    per_class = {}
    for name in sorted(set(refined.refs) - {"all"}):
        if refined.refs[name] == 0:
            continue
        mine = np.array([c == name or (name == "vehicle" and class_group(c) == "vehicle") for c in classes_seen])
        per_class[name] = {"objects": int(mine.sum()), "ap_50": refined.ap(name, 0.5), "ap_70": refined.ap(name, 0.7),
                           "proposals_ap_50": raw.ap(name, 0.5), "proposals_ap_70": raw.ap(name, 0.7),
                           "mean_iou": round(float(ious_a[mine].mean()), 4) if mine.any() else 0.0,
                           "recall_70": round(float((ious_a[mine] >= 0.7).mean()), 4) if mine.any() else 0.0}
    return {
        "frames": frames, "objects": objects, "tracks": n_tracks, "reference_tracks": len(ref_tracks),
        "ap_50": refined.ap("all", 0.5), "ap_70": refined.ap("all", 0.7),
        "proposals_ap_50": raw.ap("all", 0.5), "proposals_ap_70": raw.ap("all", 0.7),
        "mean_iou": round(float(ious_a.mean()), 4) if ious_a.size else 0.0,
        "recall_50": round(float((ious_a >= 0.5).mean()), 4) if ious_a.size else 0.0,
        "recall_70": round(float((ious_a >= 0.7).mean()), 4) if ious_a.size else 0.0,
        "heading_within_30": round(float(np.mean(headings)), 4) if headings else 0.0,
        "heading_within_30_moving": (round(float(np.mean(headings_moving)), 4) if headings_moving else None)
        if not any_sensor_frame else None,
        "id_switches": switches, "fragments": fragments,
        "seconds_per_frame": round(seconds / max(frames, 1), 3),
        "per_class": per_class,
    }


def run(args) -> dict:
    if int(args.min_points) < 1:
        raise InputError(f"--min-points must be >= 1, got {args.min_points}")
    if int(args.frames) < 0:
        raise InputError(f"--frames must be >= 0, got {args.frames}")
    out = evaluate(load_dataset(args.data), int(args.min_points), int(args.frames))
    out.update({"data": str(args.data), "min_points": int(args.min_points)})
    return out
