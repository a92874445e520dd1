"""The simulated annotator reads an object from its points: what the scanner did not see is a guess."""

from __future__ import annotations

import numpy as np
import pytest

from sane.effort import perceive
from sane.effort.perception import believe, point_spacing, reconcile
from sane.iou import bev_iou
from sane.synthetic.sensor import ray_grid
from sane.synthetic.shapes import ray_box

SENSOR = np.array([0.0, 0.0, 1.73])  # the road is z = 0
GRID = ray_grid(0.17, np.linspace(2.0, -24.8, 64))  # a 64-beam scanner's rays


def scan(box: np.ndarray) -> np.ndarray:
    """The returns a scanner at SENSOR gets of ``box`` alone (a car's box: z is its centre)."""
    c, s = np.cos(box[6]), np.sin(box[6])
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> box frame
    dirs = GRID.dirs.reshape(-1, 3)
    o = rot @ (SENSOR - box[:3])
    t = ray_box(o, dirs @ rot.T, box[3:6] / 2.0)
    hit = np.isfinite(t)
    return SENSOR + t[hit, None] * dirs[hit]


def car_at(x: float, y: float, yaw: float) -> np.ndarray:
    return np.array([x, y, 0.75, 4.2, 1.8, 1.5, yaw])


def mean_iou(box: np.ndarray, profile: str = "skilled", n: int = 60) -> float:
    pts = scan(box)
    return float(np.mean([bev_iou(perceive(box, pts, "Car", profile, np.random.default_rng(k)), box)
                          for k in range(n)]))


def test_the_same_draw_sees_the_same_box():
    box = car_at(12.0, 4.0, 0.4)
    pts = scan(box)
    a = perceive(box, pts, "Car", "skilled", np.random.default_rng(1))
    assert np.array_equal(a, perceive(box, pts, "Car", "skilled", np.random.default_rng(1)))
    assert not np.array_equal(a, perceive(box, pts, "Car", "skilled", np.random.default_rng(2)))


def seen_many(box: np.ndarray, n: int = 100, profile: str = "skilled") -> np.ndarray:
    pts = scan(box)
    return np.array([perceive(box, pts, "Car", profile, np.random.default_rng(k)) for k in range(n)])


def test_end_on_the_length_and_heading_are_guesses_side_on_the_width_is():
    side_on = seen_many(car_at(0.0, 12.0, 0.0))  # abeam: the whole length shows, one side
    end_on = seen_many(car_at(12.0, 0.0, 0.0))  # straight ahead: only the rear face shows
    assert np.std(end_on[:, 3]) > 3 * np.std(side_on[:, 3])  # length
    assert np.std(side_on[:, 4]) > 3 * np.std(end_on[:, 4])  # width
    assert np.std(end_on[:, 6]) > np.std(side_on[:, 6])  # heading: read off the shorter run of points


def test_the_error_grows_where_the_points_are_fewer():
    near, far = car_at(10.0, 6.0, 0.5), car_at(50.0, 30.0, 0.5)
    assert len(scan(far)) < len(scan(near)) / 5
    assert point_spacing(scan(far)) > 2 * point_spacing(scan(near))
    assert mean_iou(near) > mean_iou(far) + 0.05
    # the crowd reads the same points less well
    assert mean_iou(near, "crowd") < mean_iou(near, "skilled")


def test_the_unseen_far_side_comes_from_the_usual_size_not_the_reference():
    """A car longer than usual, seen end-on: the person cannot know its length."""
    long_car = car_at(15.0, 0.0, 0.0)
    long_car[3] = 5.6
    pts = scan(long_car)
    lengths = [perceive(long_car, pts, "Car", "skilled", np.random.default_rng(k))[3] for k in range(200)]
    assert abs(np.median(lengths) - 3.9) < 0.3  # SIZE_PRIORS["Car"].length, not 5.6
    assert np.std(lengths) > 0.3  # nobody knows one car's length better than cars vary
    # from the side the whole car shows: its length is read off the points
    side = long_car.copy()
    side[:2] = (0.0, 15.0)
    pts = scan(side)
    read = [perceive(side, pts, "Car", "skilled", np.random.default_rng(k))[3] for k in range(50)]
    assert abs(np.mean(read) - 5.6) < 0.15


def test_the_near_face_is_pinned_by_the_points():
    box = car_at(15.0, 0.0, 0.0)
    pts = scan(box)
    seen = [perceive(box, pts, "Car", "skilled", np.random.default_rng(k)) for k in range(50)]
    near_face = [s[0] - s[3] / 2.0 for s in seen]
    assert abs(np.mean(near_face) - (box[0] - box[3] / 2.0)) < 0.05


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.array([[12.0, 4.0, -0.5]])])
def test_no_points_to_read_gives_the_usual_size_around_the_points(points):
    box = car_at(12.0, 4.0, 0.4)
    seen = perceive(box, points, "Car", "skilled", np.random.default_rng(0))
    assert np.all(np.isfinite(seen)) and seen[3] > 2.0 and seen[4] > 1.0


def test_an_assists_box_is_taken_where_the_person_cannot_tell_it_wrong():
    """End-on, the far end is a guess: a box reaching 0.4 m further is as right as the person can
    tell; its near face 0.4 m off is not (the points show it)."""
    box = car_at(15.0, 0.0, 0.0)
    belief = believe(box, scan(box), "Car", "skilled", np.random.default_rng(3))
    seen = belief.box
    assert belief.edge_sigma[1] > 0.3 > 0.1 > belief.edge_sigma[0]  # far end a guess, near end read
    longer = seen.copy()
    longer[3] += 0.4
    longer[0] += 0.2  # the near face where it was, the far end 0.4 m further
    assert bev_iou(reconcile(belief, longer), longer) == pytest.approx(1.0)
    shifted = seen.copy()
    shifted[0] -= 0.4  # the near face 0.4 m short of the points
    settled = reconcile(belief, shifted)
    assert abs((settled[0] - settled[3] / 2) - (seen[0] - seen[3] / 2)) < 0.01  # the near face stays
    turned = seen.copy()
    turned[6] += 0.5
    assert np.allclose(reconcile(belief, turned), seen)
