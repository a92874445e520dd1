"""One task's QA from end to end, and agreement: with no reference on most frames, a worker is
judged by how well their boxes match the consensus of everybody (the result clusters), extra
boxes that no majority drew counted apart."""

from __future__ import annotations

from collections.abc import Mapping

from sane.qa.clusters import cluster_frame, link_tracks
from sane.qa.gold import score_gold
from sane.qa.matching import summary_with_ious
from sane.qa.parse import submissions as parse_submissions
from sane.qa.records import Cluster, QAParams, QAResult
from sane.qa.tracks import track_consistency


def score_agreement(clusters: list[Cluster], workers, anns) -> tuple[dict, dict]:
    """({worker: summary vs the result clusters}, {worker: track consistency vs consensus tracks})."""
    agreement, agreement_tracks = {}, {}
    for w in workers:
        ious, inst = [], []
        extra = 0
        for c in clusters:
            mine = [k for k, (mw, _) in enumerate(c.members) if mw == w]
            if not c.in_result:
                extra += len(mine)
                continue
            if mine:
                item = anns[w]["items"][c.members[mine[0]][1]]
                ious.append(float(c.member_ious[mine[0]]))
                inst.append((c.frame, c.track_id, item.track_id))
            else:
                ious.append(0.0)
                inst.append((c.frame, c.track_id, None))
        agreement[w] = {**summary_with_ious(ious), "boxes": len(anns[w]["items"]), "extra_boxes": int(extra)}
        agreement_tracks[w] = track_consistency(inst)
    return agreement, agreement_tracks


def aggregate(submissions, reference=None, trust: Mapping | None = None, *, gold_frames=None,
              params: QAParams | None = None) -> QAResult:
    """Aggregate one task's submissions.

    submissions: {worker: [(frame, track_id, class, box), ...]} (or a list, workers named "0",
    "1", ...); items may also be ``Annotation`` or dicts with frame/track_id/class/box.
    reference: optional list of items of the same shape (gold boxes); gold_frames: the frames it
    covers (default: the frames it has boxes on; a gold frame with no box scores extra boxes only
    through agreement). trust: {worker: weight >= 0} for the consensus (default 1 each).
    """
    params = params or QAParams()
    workers, trust_map, anns, frames = parse_submissions(submissions, trust)

    clusters: list[Cluster] = []
    for f in frames:
        clusters.extend(cluster_frame(f, workers, anns, trust_map, params))
    link_tracks(clusters, workers, anns, trust_map)

    agreement, agreement_tracks = score_agreement(clusters, workers, anns)
    result = QAResult(workers, clusters, agreement, agreement_tracks, params=params, trust=trust_map)
    if reference is not None:
        score_gold(result, anns, reference, gold_frames)
    return result
