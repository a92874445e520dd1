"""sane.qa: hand-computed consensus, agreement and gold scores; matching; track consistency."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sane.errors import InputError
from sane.iou import bev_iou_matrix
from sane.qa import (
    QAParams,
    aggregate,
    consensus_box,
    consensus_yaw,
    match_boxes,
    quality,
    score_boxes,
    track_consistency,
    trust_update,
    weighted_median,
)

FIELDS = ("x", "y", "z", "length", "width", "height", "yaw")
CAR = np.array([10.0, 5.0, -0.8, 4.0, 1.8, 1.5, 0.3])


def shifted(box, dx=0.0, dy=0.0, **changes):
    b = np.array(box, dtype=np.float64)
    b[0] += dx
    b[1] += dy
    for k, v in changes.items():
        b[FIELDS.index(k)] = v
    return b


def along(box, d):
    """The box moved by d metres along its own heading."""
    return shifted(box, d * np.cos(box[6]), d * np.sin(box[6]))


def across(box, d):
    return shifted(box, -d * np.sin(box[6]), d * np.cos(box[6]))


# --- robust statistics --------------------------------------------------------------------------


def test_weighted_median_hand_values():
    assert weighted_median([1, 2, 3]) == 2
    assert weighted_median([1, 3]) == 2  # exactly half: the mean of the two middle values
    assert weighted_median([1, 3], [0.9, 0.1]) == 1
    assert weighted_median([1, 2, 100], [1, 0, 1]) == pytest.approx(50.5)  # weightless value ignored
    assert weighted_median([5, 1, 100, 2, 3]) == 3


def test_consensus_yaw_handles_pi_flips_and_wrap():
    assert consensus_yaw([0.1, 0.12 + np.pi, 0.08]) == pytest.approx(0.1, abs=1e-9)
    # two of three drawn backwards: the heading follows the majority, the axis stays
    y = consensus_yaw([0.1, 0.12 + np.pi, 0.08 + np.pi])
    assert abs(np.angle(np.exp(1j * (y - (0.1 + np.pi))))) < 0.03
    # around the +-pi seam
    y = consensus_yaw([3.13, -3.13, 3.12])
    assert abs(np.angle(np.exp(1j * (y - 3.13)))) < 0.011
    # an outlier heading does not drag the median
    assert consensus_yaw([0.30, 0.31, 1.5]) == pytest.approx(0.31)


def test_consensus_box_rejects_one_outlier_of_three():
    boxes = [shifted(CAR, 0.01, -0.02), shifted(CAR, -0.02, 0.01), across(CAR, 2.0)]
    c = consensus_box(boxes)
    for good in boxes[:2]:
        assert np.hypot(*(c[:2] - good[:2])) < 0.05


# --- the three-worker case of the issue -------------------------------------------------------------


@pytest.mark.parametrize("offset", [across, along])
@pytest.mark.parametrize("outlier_first", [False, True])
def test_three_workers_one_off_by_two_metres(offset, outlier_first):
    good_a = shifted(CAR, 0.01, -0.02, length=4.02)
    good_b = shifted(CAR, -0.02, 0.01, width=1.78)
    bad = offset(CAR, 2.0)
    subs = {"a": [(0, 1, "Car", good_a)], "b": [(0, 5, "Car", good_b)], "c": [(0, 9, "Car", bad)]}
    if outlier_first:
        subs = {"c": subs["c"], "a": subs["a"], "b": subs["b"]}
    res = aggregate(subs)
    result = res.result_clusters()
    assert len(result) == 1
    box = result[0].box
    for good in (good_a, good_b):
        assert np.hypot(*(box[:2] - good[:2])) < 0.05
        assert np.all(np.abs(box[3:6] - good[3:6]) < 0.05)
    assert abs(box[6] - CAR[6]) < 1e-9
    # the outlier either joined the cluster (along: IoU 1/3) or stands alone (across: no overlap)
    expected = 1.0 if offset is along else 2 / 3
    assert result[0].agreement == pytest.approx(expected)
    # it ranks last in agreement with the consensus
    agree = {w: res.agreement[w]["mean_iou"] * res.agreement[w]["recall_50"] for w in "abc"}
    assert agree["c"] < min(agree["a"], agree["b"])


def test_worker_order_does_not_change_the_consensus():
    rng = np.random.default_rng(0)
    ref = [shifted(CAR, 8.0 * k, 0.0) for k in range(4)]
    subs = {w: [(f, k, "Car", r + np.r_[rng.normal(0, 0.1, 2), 0, rng.normal(0, 0.05, 3), rng.normal(0, 0.02)])
                for f in range(2) for k, r in enumerate(ref)] for w in "abcd"}
    base = aggregate(subs)
    for perm in itertools.permutations("abcd"):
        other = aggregate({w: subs[w] for w in perm})
        got = sorted(tuple(np.round(c.box, 9)) for c in other.clusters)
        assert got == sorted(tuple(np.round(c.box, 9)) for c in base.clusters)


def test_trust_weights_the_consensus():
    a, b = shifted(CAR, 0.0, 0.0), shifted(CAR, 0.3, 0.0)
    res = aggregate({"a": [(0, 1, "Car", a)], "b": [(0, 1, "Car", b)]}, trust={"a": 0.9, "b": 0.1})
    # two boxes are combined by their trust-weighted mean (issue 17), not one of them taken whole
    assert res.clusters[0].box[0] == pytest.approx(a[0] + 0.1 * 0.3)
    assert res.clusters[0].weighted_agreement == pytest.approx(1.0)
    res = aggregate({"a": [(0, 1, "Car", a)], "b": [(0, 1, "Car", b)]})
    assert res.clusters[0].box[0] == pytest.approx(a[0] + 0.15)


def test_class_vote_and_spurious_boxes():
    far = shifted(CAR, 30.0, 0.0)
    subs = {"a": [(0, 1, "Car", CAR)], "b": [(0, 1, "Van", CAR)], "c": [(0, 1, "Car", CAR), (0, 2, "Car", far)]}
    res = aggregate(subs)
    assert len(res.clusters) == 2
    main = next(c for c in res.clusters if c.in_result)
    spurious = next(c for c in res.clusters if not c.in_result)
    assert main.class_name == "Car" and main.agreement == 1.0
    assert spurious.agreement == pytest.approx(1 / 3)
    assert res.agreement["c"]["extra_boxes"] == 1 and res.agreement["a"]["extra_boxes"] == 0
    assert res.agreement["b"]["recall_50"] == 1.0


# --- scores against a reference: hand-computed -------------------------------------------------


REF = [np.array([20.0 * k, 0.0, 0.0, 4.0, 2.0, 1.5, 0.0]) for k in range(3)]


def test_recall_and_mean_iou_hand_values():
    # exact (IoU 1); moved 2 m along the 4 m length (inter 2x2=4, union 8+8-4=12: 1/3); missing (0)
    worker = [(0, 1, "Car", REF[0]), (0, 2, "Car", shifted(REF[1], 2.0))]
    res = aggregate({"w": worker}, reference=[(0, k, "Car", r) for k, r in enumerate(REF)])
    g = res.gold["w"]
    assert g["objects"] == 3
    assert g["ious"] == pytest.approx([1.0, 1 / 3, 0.0])
    assert g["mean_iou"] == pytest.approx(2 / 3)  # IoU = 0 left out of the mean ...
    assert g["std_iou"] == pytest.approx(1 / 3)
    assert g["recall_50"] == pytest.approx(1 / 3)  # ... but it counts against recall


def test_zero_iou_box_is_excluded_from_mean_counted_in_recall():
    # moved 1 m (inter 3x2=6, union 10: 0.6); the third box is drawn 5 m beside its object: IoU 0
    worker = [(0, 1, "Car", REF[0]), (0, 2, "Car", shifted(REF[1], 1.0)), (0, 3, "Car", shifted(REF[2], 0.0, 5.0))]
    res = aggregate({"w": worker}, reference=[(0, k, "Car", r) for k, r in enumerate(REF)])
    g = res.gold["w"]
    assert g["ious"] == pytest.approx([1.0, 0.6, 0.0])
    assert g["mean_iou"] == pytest.approx(0.8)
    assert g["std_iou"] == pytest.approx(0.2)
    assert g["recall_50"] == pytest.approx(2 / 3)
    assert g["recall_70"] == pytest.approx(1 / 3)


def test_consensus_scored_against_reference_and_gold_frames_only():
    ref = [(0, k, "Car", r) for k, r in enumerate(REF)]
    good = [(f, k, "Car", r) for f in (0, 1) for k, r in enumerate(REF)]
    half = [(f, k, "Car", shifted(r, 1.0)) for f in (0, 1) for k, r in enumerate(REF)]
    res = aggregate({"a": good, "b": good, "c": half}, reference=ref)
    assert res.gold_frames == [0]  # frame 1 has no reference: not scored
    assert res.gold["a"]["objects"] == 3 and res.gold["a"]["mean_iou"] == pytest.approx(1.0)
    assert res.gold["c"]["mean_iou"] == pytest.approx(0.6)
    assert res.consensus_gold["mean_iou"] == pytest.approx(1.0)
    assert res.consensus_gold["recall_50"] == 1.0
    # an explicit empty gold frame adds no objects
    res = aggregate({"a": good}, reference=ref, gold_frames=[0, 1])
    assert res.gold["a"]["objects"] == 3


# --- matching --------------------------------------------------------------------------------------


def _brute_force_total(iou: np.ndarray) -> float:
    m, k = iou.shape
    best = 0.0
    if m <= k:
        for perm in itertools.permutations(range(k), m):
            best = max(best, sum(iou[i, perm[i]] for i in range(m)))
    else:
        for perm in itertools.permutations(range(m), k):
            best = max(best, sum(iou[perm[j], j] for j in range(k)))
    return best


def test_match_boxes_is_optimal_and_one_to_one():
    rng = np.random.default_rng(3)
    for _ in range(40):
        m, k = rng.integers(0, 5, size=2)
        a = np.column_stack([rng.uniform(0, 6, (m, 2)), np.zeros(m), rng.uniform(1, 4, (m, 2)), np.ones(m),
                             rng.uniform(-np.pi, np.pi, m)])
        b = np.column_stack([rng.uniform(0, 6, (k, 2)), np.zeros(k), rng.uniform(1, 4, (k, 2)), np.ones(k),
                             rng.uniform(-np.pi, np.pi, k)])
        match = match_boxes(a, b)
        assert len(set(match.rows.tolist())) == len(match) == len(set(match.cols.tolist()))
        if m and k:
            iou = bev_iou_matrix(a, b)
            assert match.ious.sum() == pytest.approx(_brute_force_total(iou))
            assert np.all(match.ious > 0)


def test_match_boxes_min_iou_and_score_boxes():
    a = [REF[0], shifted(REF[1], 2.0)]
    m = match_boxes(a, REF, min_iou=0.5)
    assert m.rows.tolist() == [0] and m.cols.tolist() == [0]
    assert score_boxes(a, REF).tolist() == pytest.approx([1.0, 1 / 3, 0.0])
    assert len(match_boxes(np.zeros((0, 7)), REF)) == 0


# --- tracks ----------------------------------------------------------------------------------------


def test_track_consistency_hand_case():
    inst = [(0, 1, 7), (1, 1, 7), (2, 1, None), (3, 1, 8), (4, 1, 8),  # switch + fragmentation
            (0, 2, 9), (1, 2, 9), (2, 2, 9),  # clean
            (0, 3, 9), (1, 3, -1), (5, -1, 4)]  # 9 also covers track 3: merged; -1 no identity
    t = track_consistency(inst)
    assert t == {"tracks": 3, "id_switches": 1, "fragmentations": 1, "fragmented_tracks": 1, "merged_tracks": 1}


def test_consensus_tracks_and_worker_id_switch():
    # two cars over four frames, moving 0.5 m per frame; each worker numbers tracks its own way
    def car(k, f):
        return shifted(CAR, 0.5 * f, 6.0 * k)

    subs = {
        "a": [(f, 10 + k, "Car", car(k, f)) for f in range(4) for k in range(2)],
        "b": [(f, 20 + k, "Car", car(k, f)) for f in range(4) for k in range(2)],
        # c swaps its two ids from frame 2 on
        "c": [(f, (30 + k) if f < 2 else (31 - k), "Car", car(k, f)) for f in range(4) for k in range(2)],
    }
    res = aggregate(subs)
    assert len(res.clusters) == 8
    ids = {}
    for c in res.clusters:
        ids.setdefault(round((float(c.box[1]) - CAR[1]) / 6.0), set()).add(c.track_id)
    assert sorted(len(v) for v in ids.values()) == [1, 1] and ids[0] != ids[1]
    assert res.agreement_tracks["a"]["id_switches"] == 0
    assert res.agreement_tracks["c"]["id_switches"] == 2  # one per consensus track
    assert res.agreement_tracks["c"]["merged_tracks"] == 2


# --- trust and inputs ------------------------------------------------------------------------------


def test_trust_update_moves_towards_evidence():
    good = {"objects": 10, "mean_iou": 0.9, "recall_50": 1.0}
    bad = {"objects": 10, "mean_iou": 0.5, "recall_50": 0.2}
    assert trust_update(0.5, gold=good) > 0.5 > trust_update(0.5, gold=bad)
    assert trust_update(0.5) == 0.5
    assert trust_update(0.5, agreement=good) == pytest.approx(0.7 * 0.5 + 0.3 * 0.95)
    assert quality({"objects": 0, "mean_iou": 0, "recall_50": 0}) is None


def test_bad_input_raises_input_error():
    with pytest.raises(InputError):
        aggregate({})
    with pytest.raises(InputError):
        aggregate({"a": [(0, 1, "Car", [1, 2, 3])]})
    with pytest.raises(InputError):
        aggregate({"a": [(0, 1, "Car", CAR)]}, trust={"a": -1})
    with pytest.raises(InputError):
        aggregate({"a": [(0, 1, "Car", CAR), (0, 1, "Car", shifted(CAR, 9))]})
    with pytest.raises(InputError):
        aggregate({"a": [("x",)]})


def test_result_is_plain_json():
    import json

    res = aggregate({"a": [(0, 1, "Car", CAR)], "b": [(0, 2, "Car", CAR)]}, reference=[(0, 1, "Car", CAR)],
                    params=QAParams(match_iou=0.5))
    d = json.loads(json.dumps(res.to_dict()))
    assert d["params"]["match_iou"] == 0.5
    assert d["clusters"][0]["support"] == 2 and d["gold"]["a"]["mean_iou"] == 1.0
