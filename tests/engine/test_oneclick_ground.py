"""The ground under a clicked object is capped where the frame's map rode up on the object."""

from __future__ import annotations

import numpy as np

from sane.ground import GroundModel
from sane.oneclick import OneClickParams
from sane.oneclick.fit import fit_cluster
from sane.oneclick.localground import CappedGround, local_ground


def _lifted_map(lift: float) -> GroundModel:
    """A flat road at -1.7 on a 0.5 m grid, lifted by ``lift`` under x in [38, 42], y in [4, 6]."""
    xs = np.arange(0.0, 60.0, 0.5)
    ys = np.arange(-10.0, 10.0, 0.5)
    heights = np.full((xs.size, ys.size), -1.7)
    heights[np.ix_((xs >= 38) & (xs <= 42), (ys >= 4) & (ys <= 6))] += lift
    return GroundModel(np.array([xs[0], ys[0]]), 0.5, heights, np.ones_like(heights, dtype=bool))


def _car(lo=(38.0, 4.2), size=(4.0, 1.6), top=-0.25, n=400, seed=1):
    rng = np.random.default_rng(seed)
    x = rng.uniform(lo[0], lo[0] + size[0], n)
    y = rng.uniform(lo[1], lo[1] + size[1], n)
    z = rng.uniform(-1.2, top, n)
    return np.column_stack([x, y, z])


def test_a_map_lifted_under_a_car_is_capped_near_the_road():
    prm = OneClickParams()
    car = _car()
    lifted = local_ground(_lifted_map(0.7), car, prm)
    assert isinstance(lifted, CappedGround)
    under = lifted.height_at(car[:, :2])
    assert np.all(under <= -1.7 + prm.ground_cap_above + 1e-9)
    assert lifted.height_above(car).max() > 0.95  # the car's top over (nearly) the road, not over its sills
    far = lifted.height_at(np.array([[10.0, 0.0]]))
    assert far[0] == -1.7  # away from the car the map is the map
    # a flat map, or a kerb-high step, is left alone
    flat = _lifted_map(0.0)
    assert local_ground(flat, car, prm) is flat
    kerb = _lifted_map(0.15)
    assert local_ground(kerb, car, prm) is kerb
    off = _lifted_map(0.7)
    assert local_ground(off, car, OneClickParams(ground_disc=0.0)) is off


def test_the_capped_ground_gives_the_car_its_height_and_size():
    car = _car()
    prm = OneClickParams()
    raw = fit_cluster(car, _lifted_map(0.7), prm)
    capped = fit_cluster(car, local_ground(_lifted_map(0.7), car, prm), prm)
    assert capped.top_above_ground > raw.top_above_ground + 0.2
    assert capped.box[2] - capped.box[5] / 2 < -1.2  # the bottom near the road (-1.7 + the cap)
