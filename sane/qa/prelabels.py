"""Agreement that pre-labels made: which boxes are a pre-label taken as it came, per worker and per cluster.

Two workers who accept the same untouched pre-label (a proposal, a whole-track pre-label of the
``auto`` tool) agree by construction, whether or not either looked. So a box that equals a shown
pre-label (centre and size within ``UNCHANGED_TOL_M``, heading within ``UNCHANGED_TOL_YAW``) is
marked with that pre-label; in a cluster, all the members that carry the same mark are one vote
(``independent_support``), and a cluster whose every member carries it is ``shared_only``. Per
worker: the share of boxes and of tracks (every box of the track a pre-label as it came) accepted
unchanged, and on gold frames the unchanged boxes that no reference box confirms (``unchecked_errors``):
a worker who accepts everything accepts those too, and a decoy (``sane.autolabel.decoy``) makes sure
every task with gold frames has one.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from sane.boxes import wrap_yaw
from sane.iou import bev_iou_matrix

UNCHANGED_TOL_M = 0.01  # 1 cm: below the tool's smallest nudge (5 cm), above the payload's 5 mm steps
UNCHANGED_TOL_YAW = np.deg2rad(0.5)  # half the tool's smallest turn (1 degree)
GOLD_MATCH_IOU = 0.5  # an unchanged box a reference confirms


def prelabel_marks(submissions: dict, prelabels: dict) -> dict[str, list]:
    """Per worker, per annotation (in order): the ``(frame, key)`` of the shown pre-label it equals,
    or None. ``prelabels``: frame -> list of (key, (7,) box)."""
    out = {}
    for w, anns in submissions.items():
        marks = []
        for a in anns:
            shown = prelabels.get(a.frame) or []
            marks.append(next(((a.frame, key) for key, box in shown if same_box(a.box, box)), None))
        out[w] = marks
    return out


def same_box(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64).reshape(7), np.asarray(b, dtype=np.float64).reshape(7)
    turn = abs(float(wrap_yaw(a[6] - b[6])))
    return bool(np.all(np.abs(a[:6] - b[:6]) <= UNCHANGED_TOL_M) and turn <= UNCHANGED_TOL_YAW)


def worker_use(submissions: dict, marks: dict, reference=None, gold_frames=None) -> dict[str, dict]:
    """Per worker: ``boxes``, ``unchanged`` (boxes that are a pre-label as it came) and its share,
    ``tracks``, ``tracks_unchanged`` (every box of the track unchanged) and its share, and on gold
    frames ``gold_unchanged`` and ``unchecked_errors`` (unchanged boxes with no reference box at BEV
    IoU >= ``GOLD_MATCH_IOU``)."""
    gold = set(gold_frames or [])
    refs = defaultdict(list)
    for r in reference or []:
        refs[r.frame].append(np.asarray(r.box, dtype=np.float64))
    out = {}
    for w, anns in submissions.items():
        m = marks.get(w) or [None] * len(anns)
        tracks = defaultdict(list)
        for a, mark in zip(anns, m):
            tracks[a.track_id].append(mark is not None)
        unchanged = sum(x is not None for x in m)
        whole = sum(all(v) for v in tracks.values())
        on_gold = [(a, mark) for a, mark in zip(anns, m) if a.frame in gold and mark is not None]
        errors = 0
        for a, _ in on_gold:
            here = refs.get(a.frame)
            iou = bev_iou_matrix(np.asarray(a.box, dtype=np.float64)[None], np.array(here))[0].max() if here else 0.0
            errors += int(iou < GOLD_MATCH_IOU)
        out[w] = {"boxes": len(anns), "unchanged": unchanged, "share_unchanged": _share(unchanged, len(anns)),
                  "tracks": len(tracks), "tracks_unchanged": whole,
                  "share_tracks_unchanged": _share(whole, len(tracks)),
                  "gold_unchanged": len(on_gold), "unchecked_errors": errors}
    return out


def cluster_independence(clusters, marks: dict) -> list[dict]:
    """Per cluster (in order): ``independent_support`` (members, counting those that carry the same
    pre-label mark once), ``shared`` (members that are a pre-label as it came) and ``shared_only``
    (every member the same untouched pre-label, so nothing but the pre-label says the object is there)."""
    out = []
    for c in clusters:
        seen_marks = [marks.get(w, [None])[i] if i < len(marks.get(w, [])) else None for w, i in c.members]
        own = sum(m is None for m in seen_marks)
        distinct = len({m for m in seen_marks if m is not None})
        shared = len(seen_marks) - own
        out.append({"independent_support": own + distinct, "shared": shared,
                    "shared_only": bool(shared >= 2 and own == 0 and distinct == 1)})
    return out


def _share(n: int, total: int) -> float | None:
    return round(n / total, 4) if total else None
