"""The offboard pipeline over one sequence: detect, link, refine (``autolabel_scene``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sane.autolabel.detect import Detections, detect_frame
from sane.autolabel.refine import observed_extents, refine_track
from sane.boxes import to_box_frame
from sane.errors import InputError
from sane.proposals import link_tracks
from sane.tracking.egoframe import WORLD, motion_frame

LINK_GATE = 2.5  # m between a track's prediction and a detection (``link_tracks``)
LINK_MAX_GAP = 2  # frames a track may miss and still continue


@dataclass
class AutoTrack:
    """One refined track: its frames (indices into the sequence) and a box on each."""

    track_id: int
    frames: np.ndarray  # (T,) frame indices, increasing
    boxes: np.ndarray  # (T, 7), each in its frame's LiDAR frame
    class_name: str
    confidence: float
    moving: bool
    detected: np.ndarray  # (T,) bool: a detection was there (else the linker filled the gap)


@dataclass
class AutoLabels:
    tracks: list[AutoTrack]
    detections: list[Detections]  # per frame, the raw per-frame detections
    frame: str  # "world" or "sensor"
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)

    def frame_boxes(self, k: int) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray]:
        """Frame k's refined boxes: (M, 7), classes, confidences, track ids."""
        rows = [(tr, int(np.searchsorted(tr.frames, k))) for tr in self.tracks]
        rows = [(tr, j) for tr, j in rows if j < tr.frames.size and tr.frames[j] == k]
        if not rows:
            return np.zeros((0, 7)), [], np.zeros(0), np.zeros(0, dtype=np.int64)
        return (np.array([tr.boxes[j] for tr, j in rows]), [tr.class_name for tr, _ in rows],
                np.array([tr.confidence for tr, _ in rows]), np.array([tr.track_id for tr, _ in rows]))


def refine_linked(detections, linked, frames_points=None, poses=None, times=None) -> list[AutoTrack]:
    """Each track of ``linked`` (``sane.proposals.link_tracks`` over ``detections``) refined from all
    its frames (``refine_track``), but for those around the sensor (``around_the_sensor``).
    ``frames_points``: the frames' points, read for each detection's own returns where the detections
    keep their members (None: sizes from the boxes alone)."""
    n = len(detections)
    pose_list = [None] * n if poses is None else list(poses)
    t = np.arange(n) * 0.1 if times is None else np.asarray(times, dtype=np.float64).reshape(-1)
    rows: dict[int, list] = {}
    for k, (d, ids) in enumerate(zip(detections, linked.track_ids)):
        for i, key in enumerate(ids):
            own = None
            if d.members is not None and frames_points is not None:
                own = np.asarray(frames_points[k])[np.asarray(d.members[i], dtype=np.int64), :3]
            rows.setdefault(int(key), []).append((k, d.boxes[i], d.classes[i], float(d.scores[i]), True,
                                                  float(d.counts[i]), own))
    for k, fills in enumerate(linked.filled):
        for key, box, cls, score in fills:
            rows.setdefault(int(key), []).append((k, np.asarray(box, dtype=np.float64), cls, float(score), False,
                                                  0.0, None))
    tracks = []
    for key in sorted(rows):
        items = sorted(rows[key], key=lambda r: r[0])
        ks = np.array([r[0] for r in items], dtype=np.int64)
        boxes = np.array([r[1] for r in items])
        det = np.array([r[4] for r in items], dtype=bool)
        counts = np.array([r[5] for r in items])
        extents = np.array([observed_extents(r[6], r[1]) if r[6] is not None else np.full(2, np.nan) for r in items])
        ref = refine_track(boxes, [r[3] for r in items], [r[2] for r in items], det, counts,
                           [pose_list[k] for k in ks], t[ks], extents)
        track = AutoTrack(key, ks, ref.boxes, ref.class_name, ref.confidence, ref.moving, det)
        if not around_the_sensor(track):  # the scanner's own vehicle
            tracks.append(track)
    return tracks


def around_the_sensor(track: AutoTrack) -> bool:
    """A track whose box holds the sensor itself (in bird's-eye view) on most of its frames: the
    returns of the vehicle carrying the scanner, never another object."""
    local = np.array([to_box_frame(np.zeros((1, 3)), b)[0, :2] for b in track.boxes])
    inside = np.all(np.abs(local) <= track.boxes[:, 3:5] / 2.0, axis=1)
    return bool(inside.mean() > 0.5)


def autolabel_scene(frames_points, poses=None, times=None, *, scorer=None, sensor=None,
                    detections=None) -> AutoLabels:
    """Track proposals for a sequence: ``frames_points`` a list of (N, >=3) arrays (each in its
    LiDAR frame), ``poses`` world_from_lidar per frame (None where missing), ``times`` (s).

    ``detections``: per-frame ``Detections`` already made (the platform's stored proposals); else
    each frame is detected here (``detect_frame`` with ``scorer`` and ``sensor``).
    """
    pts = list(frames_points)
    n = len(pts)
    pose_list = [None] * n if poses is None else list(poses)
    if len(pose_list) != n:
        raise InputError(f"{len(pose_list)} poses for {n} frames")
    t = np.arange(n) * 0.1 if times is None else np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size != n:
        raise InputError(f"{t.size} times for {n} frames")
    started = time.perf_counter()
    dets = list(detections) if detections is not None else [detect_frame(p, scorer, sensor) for p in pts]
    if len(dets) != n:
        raise InputError(f"{len(dets)} frames of detections for {n} frames")
    detected_at = time.perf_counter()
    frame = motion_frame(pose_list)
    linked = link_tracks([d.boxes for d in dets], [d.classes for d in dets],
                         poses=pose_list if frame == WORLD else None, timestamps=t, gate=LINK_GATE,
                         max_gap=LINK_MAX_GAP, scores_per_frame=[d.scores for d in dets])
    tracks = refine_linked(dets, linked, pts, pose_list, t)
    done = time.perf_counter()
    return AutoLabels(tracks, dets, frame, done - started,
                      {"detect": detected_at - started, "link_refine": done - detected_at})
