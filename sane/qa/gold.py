"""Gold scores: on frames with reference boxes, each worker and the consensus itself are scored
against the reference, the one measure of correctness that does not depend on the crowd."""

from __future__ import annotations

import numpy as np

from sane.qa.confidence import score_confidence
from sane.qa.matching import match_boxes, summary_with_ious
from sane.qa.parse import annotations, indexed
from sane.qa.records import Annotation, QAResult, sort_key
from sane.qa.tracks import track_consistency


def score_against(anns_w, frames, targets: dict, min_iou: float):
    """IoUs of every target box (per frame: (boxes, track ids)) against one worker's boxes, and
    the track-consistency instances (frame, target track, worker track or None)."""
    ious, instances = [], []
    for f in frames:
        t_boxes, t_tracks = targets.get(f, (np.zeros((0, 7)), []))
        if len(t_tracks) == 0:
            continue
        mine = anns_w.get(f, [])
        h_boxes = np.array([anns_w["items"][i].box for i in mine]).reshape(-1, 7)
        m = match_boxes(h_boxes, t_boxes, min_iou)
        frame_ious = np.zeros(len(t_tracks))
        frame_ious[m.cols] = m.ious
        hyp = [None] * len(t_tracks)
        for r, c in zip(m.rows, m.cols):
            hyp[c] = anns_w["items"][mine[r]].track_id
        ious.extend(frame_ious.tolist())
        instances.extend((f, t, h) for t, h in zip(t_tracks, hyp))
    return ious, instances


def score_gold(result: QAResult, anns: dict, reference, gold_frames=None) -> None:
    """Fill ``result``'s gold fields: every worker and the result clusters against ``reference``
    on ``gold_frames`` (default: the frames the reference has boxes on)."""
    params = result.params
    ref = annotations(reference, "reference")
    gold = sorted(set(gold_frames) if gold_frames is not None else {a.frame for a in ref}, key=sort_key)
    gold_set = set(gold)
    targets: dict = {}
    for a in ref:
        if a.frame in gold_set:
            boxes, tracks = targets.setdefault(a.frame, ([], []))
            boxes.append(a.box)
            tracks.append(a.track_id)
    targets = {f: (np.array(b).reshape(-1, 7), t) for f, (b, t) in targets.items()}
    result.gold_frames = gold
    for w in result.workers:
        ious, inst = score_against(anns[w], gold, targets, params.score_iou)
        result.gold[w] = {**summary_with_ious(ious), "confidence": score_confidence(ious)}
        result.gold_tracks[w] = track_consistency(inst)
    cons_items = [Annotation(c.frame, c.track_id, c.class_name, c.box) for c in result.clusters if c.in_result]
    ious, inst = score_against(indexed(cons_items), gold, targets, params.score_iou)
    result.consensus_gold = {**summary_with_ious(ious), "tracks": track_consistency(inst),
                             "confidence": score_confidence(ious)}
