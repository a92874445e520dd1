"""sane.qa after issue 17: trust decides membership as well as geometry, two boxes are combined, the
agreed track id is kept, and every gold score says how many objects it rests on and how sure it is."""

from __future__ import annotations

import numpy as np
import pytest

from sane.qa import aggregate, consensus_box
from sane.qa.confidence import MIN_GOLD_OBJECTS, bootstrap_mean_iou, score_confidence, wilson_interval
from sane.qa.matching import score_boxes

CAR = np.array([10.0, 5.0, -0.8, 4.0, 1.8, 1.5, 0.3])


def scene_objects(n: int = 12) -> list[np.ndarray]:
    """n cars on a grid, far enough apart that no two overlap."""
    return [CAR + np.r_[8.0 * (k % 4), 6.0 * (k // 4), 0, 0, 0, 0, 0] for k in range(n)]


def test_one_good_worker_and_two_distrusted_ones_keep_the_good_boxes():
    """The good worker draws every object well; the two bad ones (low trust) each draw a third of them,
    the same third, badly placed, plus the same two phantom boxes. Unweighted membership (a share of
    heads) would drop two thirds of the objects and keep the phantoms; trust-weighted keeps the good boxes."""
    truth = scene_objects(12)
    rng = np.random.default_rng(3)
    good = [(0, k, "Car", b + np.r_[rng.normal(0, 0.05, 2), 0, 0, 0, 0, 0]) for k, b in enumerate(truth)]
    phantoms = [CAR + np.r_[0, -20.0, 0, 0, 0, 0, 0], CAR + np.r_[40.0, 0, 0, 0, 0, 0, 0]]

    def bad(seed):
        r = np.random.default_rng(seed)
        boxes = [b + np.r_[0.9 + r.normal(0, 0.05), 0.4, 0, 0, 0, 0, 0] for b in truth[:4]] + phantoms
        return [(0, 100 + k, "Car", b) for k, b in enumerate(boxes)]

    subs = {"good": good, "bad1": bad(1), "bad2": bad(2)}
    trust = {"good": 0.9, "bad1": 0.1, "bad2": 0.1}
    res = aggregate(subs, reference=[(0, k, "Car", b) for k, b in enumerate(truth)], trust=trust)
    kept = np.array([c.box for c in res.result_clusters()])
    ious = score_boxes(kept, np.array(truth))
    assert np.mean(ious >= 0.5) == 1.0  # recall: every object the good worker drew
    assert res.consensus_gold["recall_50"] == 1.0 and res.consensus_gold["objects"] == 12
    assert len(kept) == 12  # and nothing the distrusted pair agree on alone (the phantoms)
    # the shapes follow the good worker too, on the objects all three drew
    for k in range(4):
        c = next(c for c in res.result_clusters() if np.hypot(*(c.box[:2] - truth[k][:2])) < 1.5)
        assert np.hypot(*(c.box[:2] - good[k][3][:2])) < 0.2
    # with equal trust the same boxes are a share of heads again: the good worker alone is a minority
    flat = aggregate(subs, trust={"good": 0.5, "bad1": 0.5, "bad2": 0.5})
    assert len(flat.result_clusters()) == 6


def test_zero_trust_changes_membership():
    a = [(0, 1, "Car", CAR)]
    far = [(0, 1, "Car", CAR + np.r_[20.0, 0, 0, 0, 0, 0, 0])]
    res = aggregate({"a": a, "b": far, "c": far}, trust={"a": 1.0, "b": 0.0, "c": 0.0})
    assert [tuple(c.box[:2]) for c in res.result_clusters()] == [tuple(CAR[:2])]
    nobody = aggregate({"a": a, "b": far, "c": far}, trust={"a": 0.0, "b": 0.0, "c": 0.0})
    assert [tuple(c.box[:2]) for c in nobody.result_clusters()] == [tuple(CAR[:2] + [20.0, 0])]  # heads again


def test_two_workers_are_combined_by_trust():
    a, b = CAR.copy(), CAR + np.r_[0.4, -0.2, 0.1, 0.2, 0.0, 0.0, 0.1]
    box = consensus_box([a, b], [0.75, 0.25])
    assert np.allclose(box[:6], 0.75 * a[:6] + 0.25 * b[:6])
    assert box[6] == pytest.approx(0.3 + 0.25 * 0.1)
    # a box drawn front-to-back is the same footprint: the heading still combines, not flips
    flipped = b.copy()
    flipped[6] = b[6] - np.pi
    assert consensus_box([a, flipped], [0.75, 0.25])[6] == pytest.approx(0.3 + 0.25 * 0.1)
    # three or more keep the robust median: one outlier cannot move it
    assert consensus_box([a, a, CAR + np.r_[5.0, 0, 0, 0, 0, 0, 0]])[0] == pytest.approx(a[0])


def test_agreed_track_ids_are_kept():
    def car(k, f):
        return CAR + np.r_[0.5 * f, 6.0 * k, 0, 0, 0, 0, 0]

    # every worker calls the van 0 and the car 1, though the car comes first in the frame order
    subs = {w: [(f, 1, "Car", car(0, f)) for f in range(3)] + [(f, 0, "Van", car(1, f)) for f in range(1, 3)]
            for w in "abc"}
    res = aggregate(subs)
    by_class = {c.class_name: c.track_id for c in res.clusters}
    assert by_class == {"Car": 1, "Van": 0}
    # where workers disagree, a new id that no kept id collides with
    subs = {"a": [(f, 4, "Car", car(0, f)) for f in range(2)], "b": [(f, 7, "Car", car(0, f)) for f in range(2)],
            "c": [(f, 9, "Car", car(0, f)) for f in range(2)] + [(f, 0, "Van", car(1, f)) for f in range(2)],
            }
    subs["a"] += [(f, 0, "Van", car(1, f)) for f in range(2)]
    subs["b"] += [(f, 0, "Van", car(1, f)) for f in range(2)]
    res = aggregate(subs)
    ids = {c.class_name: c.track_id for c in res.clusters}
    assert ids["Van"] == 0 and ids["Car"] not in (0,) and len({c.track_id for c in res.clusters}) == 2


def test_gold_scores_carry_their_confidence():
    truth = scene_objects(3)
    res = aggregate({"a": [(0, k, "Car", b) for k, b in enumerate(truth[:2])]},
                    reference=[(0, k, "Car", b) for k, b in enumerate(truth)])
    conf = res.gold["a"]["confidence"]
    assert conf["objects"] == 3 and not conf["enough"] and conf["min_objects"] == MIN_GOLD_OBJECTS
    lo, hi = conf["recall_50_ci"]
    assert lo < 2 / 3 < hi and hi - lo > 0.5  # three objects say little
    assert res.consensus_gold["confidence"]["objects"] == 3


def test_intervals_by_hand():
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)  # Wilson's 95 % interval of 8 / 10
    assert wilson_interval(0, 0) is None and wilson_interval(5, 5)[1] == 1.0
    assert bootstrap_mean_iou([0.0, 0.0]) is None
    lo, hi = bootstrap_mean_iou([0.8] * 20)
    assert lo == hi == pytest.approx(0.8)
    wide = bootstrap_mean_iou([0.3, 0.9, 0.6])
    narrow = bootstrap_mean_iou([0.3, 0.9, 0.6] * 20)
    assert wide[1] - wide[0] > narrow[1] - narrow[0] > 0
    assert bootstrap_mean_iou([0.3, 0.9, 0.6]) == wide  # seeded: the same report every time
    assert score_confidence([0.9] * MIN_GOLD_OBJECTS)["enough"]


@pytest.mark.parametrize("n", [1, 3, 7, 10, 49, 137, 1000])
def test_wilson_interval_always_holds_the_share_itself(n):
    # all successes / none: the bounds are exactly 1 and 0, never 1 - 1e-16 (a gold recall of 1.0 is inside)
    assert wilson_interval(n, n)[1] == 1.0 and wilson_interval(0, n)[0] == 0.0
    for k in range(0, n + 1, max(1, n // 7)):
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
