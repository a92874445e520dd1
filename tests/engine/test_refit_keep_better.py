"""The re-fit (G) never leaves a box fitting its points worse than before: the better of the re-fit
and the box as it was, judged on the object's points alone (``sane.oneclick.compare``), and a
short box over points with no faces (a person) keeps its heading and size."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import points_in_box
from sane.errors import InputError
from sane.oneclick import OneClickParams, better_fit, fit_box_to_points, refit_keep_better
from sane.oneclick.compare import held

GROUND = -1.7


def _car_points(centre=(15.0, 3.0), yaw=0.4, size=(4.2, 1.8), height=1.5, n=1500, seed=0):
    """A car's scan: points filling its box (a solid body seen from everywhere), on flat ground."""
    rng = np.random.default_rng(seed)
    local = np.column_stack([rng.uniform(-size[0] / 2, size[0] / 2, n), rng.uniform(-size[1] / 2, size[1] / 2, n)])
    c, s = np.cos(yaw), np.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + centre
    z = rng.uniform(GROUND + 0.3, GROUND + height, n)
    return np.column_stack([xy, z]), np.array([*centre, GROUND + height / 2, *size, height, yaw])


def _person_points(centre=(8.0, -2.0), n=300, seed=1):
    """A person: a round column of points 0.5 m across, 1.75 m tall."""
    rng = np.random.default_rng(seed)
    r, a = 0.25 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(GROUND + 0.3, GROUND + 1.75, n)
    return np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), z])


def test_better_fit_prefers_the_box_that_holds_more_of_the_points():
    pts, truth = _car_points()
    shifted = truth.copy()
    shifted[0] += 1.2  # a third of the car sticks out
    choice = better_fit(pts, shifted, truth, GROUND_MODEL)
    assert choice.kept == "after" and np.allclose(choice.box, truth)
    assert choice.held_after > choice.held_before and choice.total >= choice.held_after
    back = better_fit(pts, truth, shifted, GROUND_MODEL)  # the other way round: the truth stays
    assert back.kept == "before" and np.allclose(back.box, truth) and "fewer" in back.reason


def test_at_equal_coverage_the_tighter_box_wins_and_a_tie_keeps_the_box_as_it_was():
    pts, truth = _car_points()
    loose = truth.copy()
    loose[3:6] *= 1.3  # holds every point too, in twice the volume
    assert better_fit(pts, loose, truth, GROUND_MODEL).kept == "after"
    assert better_fit(pts, truth, loose, GROUND_MODEL).kept == "before"
    nudged = truth.copy()
    nudged[3] *= 1.02  # as many points, barely larger: nothing to gain, the box as it was
    choice = better_fit(pts, truth, nudged, GROUND_MODEL)
    assert choice.kept == "before" and np.allclose(choice.box, truth)


def test_one_stray_point_decides_nothing():
    pts, truth = _car_points(n=60)
    stray = np.array([[truth[0] + 2.3 * np.cos(truth[6]), truth[1] + 2.3 * np.sin(truth[6]), GROUND + 1.0]])
    grown = truth.copy()
    grown[3] += 0.5  # reaches the stray point, 12 % more volume: one more point is a tie
    grown[0] += 0.25 * np.cos(truth[6])
    grown[1] += 0.25 * np.sin(truth[6])
    with_stray = np.vstack([pts, stray])
    choice = better_fit(with_stray, truth, grown, GROUND_MODEL)
    assert choice.held_after == choice.held_before + 1
    assert choice.kept == "before"


def test_points_on_the_ground_are_not_the_object():
    pts, truth = _car_points()
    rng = np.random.default_rng(3)
    ground = np.column_stack([rng.uniform(5, 25, 4000), rng.uniform(-7, 13, 4000), np.full(4000, GROUND + 0.02)])
    flat = truth.copy()
    flat[5] += 0.4  # its bottom 0.2 m under the ground, where the ground points are
    flat[2] -= 0.2
    choice = better_fit(np.vstack([pts, ground]), flat, truth, GROUND_MODEL)
    assert choice.total == pts.shape[0]  # the ground points were left out
    assert choice.kept == "after"  # as many object points, in a tighter box


def test_refit_keeps_the_original_when_the_refit_holds_fewer_points(monkeypatch):
    pts, truth = _car_points()
    import sane.oneclick.refit as refit

    wrong = truth.copy()
    wrong[6] += 0.6  # a re-fit that turned the box off the car
    monkeypatch.setattr(refit, "fit_box_to_points", lambda *a, **k: wrong.copy())
    res = refit_keep_better(pts, truth, GROUND)
    assert res.kept == "original" and np.allclose(res.box, truth)
    assert np.allclose(res.refit, wrong) and res.held_refit < res.held_original
    d = res.to_dict()
    assert d["kept"] == "original" and d["points"] == {"total": res.total, "original": res.held_original,
                                                       "refit": res.held_refit}
    assert "fewer" in d["reason"]


def test_refit_of_a_sloppy_car_box_is_kept():
    pts, truth = _car_points()
    sloppy = truth + np.array([0.5, -0.4, 0.3, 0.8, 0.5, 0.6, 0.0])
    res = refit_keep_better(pts, sloppy, GROUND)
    assert res.kept == "refit"
    assert points_in_box(pts, res.box).sum() >= points_in_box(pts, sloppy).sum()
    assert np.prod(res.box[3:6]) < np.prod(sloppy[3:6])


def test_a_person_keeps_its_heading_and_size_and_moves_onto_its_points():
    pts = _person_points()
    box = np.array([8.25, -1.85, GROUND + 0.8, 0.9, 0.55, 1.6, 0.7])  # 0.3 m off, too low
    out = fit_box_to_points(pts, box, ground=GROUND)
    assert out[6] == pytest.approx(box[6]) and np.allclose(out[3:5], box[3:5])  # no faces: heading, size kept
    centre = pts[:, :2].mean(axis=0)
    assert np.hypot(*(out[:2] - centre)) < 0.08  # just behind the points' mean (person_centre_behind)
    assert out[2] - out[5] / 2 == pytest.approx(GROUND, abs=1e-6)
    assert out[2] + out[5] / 2 == pytest.approx(pts[:, 2].max(), abs=1e-6)
    res = refit_keep_better(pts, box, GROUND)
    assert res.kept == "refit" and res.held_refit > res.held_original
    # off: the rectangle fit takes its heading from the points (a round body: any heading)
    free = fit_box_to_points(pts, box, ground=GROUND, params=OneClickParams(refit_faceless_length=0))
    assert abs(np.sin(free[6] - box[6])) > 0.3


def test_a_neighbour_beside_a_person_does_not_pull_the_box_off_it():
    person = _person_points((8.0, -2.0))
    other = _person_points((8.0, -2.75), seed=2)  # a second person 0.75 m away, in the margin
    box = np.array([8.0, -2.0, GROUND + 0.9, 0.8, 0.6, 1.8, 0.0])
    out = fit_box_to_points(np.vstack([person, other]), box, ground=GROUND)
    assert np.hypot(*(out[:2] - person[:, :2].mean(axis=0))) < 0.1


def test_a_long_box_is_no_person_even_over_few_points():
    pts, truth = _car_points(n=200)
    short = truth.copy()
    short[3] = 2.0  # a car's box drawn too short: the points spread beyond it, so it is fitted
    out = fit_box_to_points(pts, short, ground=GROUND)
    assert out[3] > 2.4  # grown to the points its margin reaches (a faceless re-fit keeps the size)


def test_a_small_car_is_no_person():
    pts, truth = _car_points(size=(2.4, 1.7))  # under 2.5 m long, but as wide as a car: its front is a face
    turned = truth.copy()
    turned[6] += 0.35
    out = fit_box_to_points(pts, turned, ground=GROUND)
    assert abs(np.sin(out[6] - truth[6])) < 0.1  # the heading comes from the points, not the hint


def test_bad_input_is_refused():
    with pytest.raises(InputError):
        refit_keep_better(np.zeros((5, 2)), np.zeros(7), GROUND)
    with pytest.raises(InputError):
        better_fit(np.zeros((5, 3)), np.zeros(6), np.zeros(7))


class _Flat:
    """A flat ground at GROUND with the one method ``better_fit`` asks of a ground model."""

    def height_above(self, points):
        return np.asarray(points)[:, 2] - GROUND


GROUND_MODEL = _Flat()


def _face_points(centre=(40.0, 0.0), n=30, seed=4):
    """A far car's scan: its rear face only (0.4 m deep strip across 1.6 m), as a scanner sees it."""
    rng = np.random.default_rng(seed)
    x = centre[0] - 1.95 + rng.uniform(0.0, 0.1, n)
    y = centre[1] + rng.uniform(-0.8, 0.8, n)
    z = rng.uniform(GROUND + 0.4, GROUND + 1.4, n)
    return np.column_stack([x, y, z])


def test_a_few_more_points_on_a_far_car_are_a_coin_toss():
    """Over a sparse face, a re-fit that holds two points more (30 against 28) is no better fit: two
    points that only one box holds split like a fair coin. Twenty more are not."""
    pts = _face_points(n=28)
    pts[:, 1] *= 0.7 / 0.8  # the face within 0.7 m of the centre line ...
    edge = np.array([[38.1, 0.78, GROUND + 1.0], [38.1, -0.78, GROUND + 1.0]])  # ... and two returns beyond
    box = np.array([40.0, 0.0, GROUND + 0.75, 3.9, 1.5, 1.5, 0.0])
    wider = box.copy()
    wider[4] = 1.62
    choice = better_fit(np.vstack([pts, edge]), box, wider, GROUND_MODEL)
    assert (choice.held_before, choice.held_after) == (28, 30)
    assert choice.kept == "before" and np.allclose(choice.box, box)
    many = np.vstack([pts, np.repeat(edge, 10, axis=0)])  # twenty returns beyond the narrow box: a real face
    assert better_fit(many, box, wider, GROUND_MODEL).kept == "after"


def test_a_footprint_smaller_than_the_class_over_the_same_points_is_no_better():
    """A far car seen by its rear face: a re-fit that shortens it to its points, below any car's length,
    cuts only its unseen length."""
    pts = _face_points(n=60)
    box = np.array([40.0, 0.0, GROUND + 0.75, 3.9, 1.62, 1.5, 0.0])
    short = box.copy()
    short[3], short[0] = 1.8, 40.0 - 1.05  # as many points, half the footprint, the near face kept
    choice = better_fit(pts, box, short, GROUND_MODEL, class_name="Car")
    assert choice.held_after == choice.held_before and choice.kept == "before"
    assert "smaller than any Car" in choice.reason and "did not see" in choice.reason
    assert better_fit(pts, box, short, GROUND_MODEL).kept == "after"  # of no known class: the tighter box
    lower = box.copy()
    lower[5], lower[2] = 1.1, GROUND + 0.55 + 0.4  # the same footprint, a top that still holds every point
    lower[2] = GROUND + 0.4 + 1.1 / 2
    assert held(pts, lower) == held(pts, box)
    assert better_fit(pts, box, lower, GROUND_MODEL).kept == "after"  # a lower top over the same points is tighter


def test_a_box_reaching_toward_the_sensor_past_its_points_loses():
    pts = _face_points(n=60)
    box = np.array([40.0, 0.0, GROUND + 0.75, 3.9, 1.62, 1.5, 0.0])
    ahead = box.copy()
    ahead[3] += 1.6  # the same points, but 1.6 m more toward the sensor, where the beams went through
    ahead[0] -= 0.8
    choice = better_fit(pts, ahead, box, GROUND_MODEL)
    assert choice.held_after == choice.held_before and choice.kept == "after" and "toward the sensor" in choice.reason
    assert better_fit(pts, box, ahead, GROUND_MODEL).kept == "before"


def test_many_more_points_win_whatever_the_share():
    pts, truth = _car_points(n=400)
    off = truth.copy()
    off[:2] += 0.6 * np.array([np.cos(truth[6]), np.sin(truth[6])])  # 0.6 m along: ~14 % of the car left out
    choice = better_fit(pts, off, truth, GROUND_MODEL)
    assert choice.kept == "after" and choice.held_after - choice.held_before > 2 * np.sqrt(choice.held_after)


def test_a_loose_rectangle_drawn_around_a_car_is_tightened():
    """A worker's rough axis-aligned rectangle over a turned car holds every point in a larger box:
    the re-fit, a car's size, wins."""
    pts, truth = _car_points(yaw=0.5)
    c, s = abs(np.cos(truth[6])), abs(np.sin(truth[6]))
    drawn = np.array([*truth[:3], truth[3] * c + truth[4] * s, truth[3] * s + truth[4] * c, truth[5], 0.0])
    choice = better_fit(pts, drawn, truth, GROUND_MODEL, class_name="Car")
    assert choice.held_after == choice.held_before and choice.kept == "after"
