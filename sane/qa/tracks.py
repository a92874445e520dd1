"""Track consistency, MOT-style: box IoU says nothing about a worker who gives one car three ids
along a sequence, so identities are counted apart, against the consensus tracks and, when the
reference has track ids, against the reference."""

from __future__ import annotations

from collections.abc import Iterable

from sane.qa.records import sort_key


def track_consistency(instances: Iterable[tuple]) -> dict:
    """ID consistency of a hypothesis against ground-truth tracks (MOT-style counts).

    ``instances``: one (frame, gt_track, hyp_track or None) per ground-truth box, None where no
    hypothesis box matched it. Ground-truth boxes with gt_track < 0 are ignored; hypothesis track
    -1 counts as matched with no identity (never a switch).
      id_switches: a matched hyp id differs from the previous matched one of the same gt track;
      fragmentations: a matched run of a gt track interrupted and resumed later;
      fragmented_tracks: gt tracks covered by more than one hyp id;
      merged_tracks: hyp ids that cover more than one gt track.
    """
    by_track: dict = {}
    for frame, gt, hyp in instances:
        if gt is None or int(gt) < 0:
            continue
        by_track.setdefault(int(gt), []).append((frame, hyp))
    switches = frags = fragmented = 0
    covered: dict = {}
    for gt, seq in by_track.items():
        seq.sort(key=lambda fh: sort_key(fh[0]))
        ids = set()
        last = None
        runs = 0
        prev_matched = False
        for _, hyp in seq:
            matched = hyp is not None
            if matched and not prev_matched:
                runs += 1
            prev_matched = matched
            if matched and int(hyp) >= 0:
                if last is not None and int(hyp) != last:
                    switches += 1
                last = int(hyp)
                ids.add(last)
                covered.setdefault(last, set()).add(gt)
        frags += max(runs - 1, 0)
        fragmented += len(ids) > 1
    return {
        "tracks": len(by_track),
        "id_switches": int(switches),
        "fragmentations": int(frags),
        "fragmented_tracks": int(fragmented),
        "merged_tracks": int(sum(len(g) > 1 for g in covered.values())),
    }
