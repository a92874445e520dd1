"""Ground model: height map from the lowest returns, RANSAC planes, the geometric segmenter."""

from __future__ import annotations

import numpy as np
import pytest

from sane.errors import InputError
from sane.ground import GroundModel, GroundParams, estimate_ground
from sane.planes import fit_plane_ransac, plane_height_at
from sane.segmentation.base import BACKGROUND, UNKNOWN_FOREGROUND, get_segmenter


def _ground_grid(rng, extent=30.0, step=0.15, z_of=lambda x, y: -1.73 + 0 * x, noise=0.01):
    x, y = np.meshgrid(np.arange(2.0, extent, step), np.arange(-extent / 2, extent / 2, step))
    x, y = x.ravel(), y.ravel()
    return np.column_stack([x, y, z_of(x, y) + rng.normal(0, noise, x.size)])


def _box_surface(rng, centre, size, n=3000, ground_z=-1.73, lift=0.25):
    """Points on the sides and top of a car-like box standing ``lift`` above the ground."""
    c = np.asarray(centre, dtype=float)
    lx, ly, lz = size
    u = rng.uniform(-0.5, 0.5, size=(n, 3)) * [lx, ly, lz]
    face = rng.integers(0, 3, n)
    u[face == 0, 0] = -lx / 2  # rear face
    u[face == 1, 1] = ly / 2  # one side
    u[face == 2, 2] = lz / 2  # roof
    z = ground_z + lift + (u[:, 2] + lz / 2) * (lz - lift) / lz
    return np.column_stack([c[0] + u[:, 0], c[1] + u[:, 1], z])


def test_flat_ground_height_and_mask():
    rng = np.random.default_rng(0)
    ground = _ground_grid(rng)
    car = _box_surface(rng, (12.0, 2.0), (4.2, 1.8, 1.5))
    pts = np.vstack([ground, car]).astype(np.float32)
    model = estimate_ground(pts)
    z = model.height_at(np.array([[5.0, 0.0], [12.0, 2.0], [25.0, -10.0]]))
    assert np.allclose(z, -1.73, atol=0.06)  # under the car too: in-painted from the road
    mask = model.ground_mask(pts, tol=0.2)
    assert mask[: len(ground)].mean() > 0.99
    assert mask[len(ground):].mean() < 0.02


def test_slope_is_followed():
    rng = np.random.default_rng(1)
    pts = _ground_grid(rng, z_of=lambda x, y: -1.73 + 0.06 * x)
    model = estimate_ground(pts)
    for x in (5.0, 15.0, 25.0):
        assert model.height_at(np.array([x, 0.0])) == pytest.approx(-1.73 + 0.06 * x, abs=0.06)
    assert model.ground_mask(pts).mean() > 0.98


def test_mirrored_echoes_below_the_road_do_not_sink_the_map():
    rng = np.random.default_rng(2)
    ground = _ground_grid(rng)
    # a patch of echoes 1 m under the road, as a glossy car's reflection produces
    pit = np.column_stack([rng.uniform(10, 12, 400), rng.uniform(-1, 1, 400), np.full(400, -2.8)])
    model = estimate_ground(np.vstack([ground, pit]))
    assert model.height_at(np.array([11.0, 0.0])) == pytest.approx(-1.73, abs=0.1)


def test_height_at_any_shape_and_outside_the_grid():
    model = estimate_ground(_ground_grid(np.random.default_rng(3)))
    assert model.height_at(np.zeros((2, 3, 2))).shape == (2, 3)
    far = model.height_at(np.array([[500.0, -500.0]]))
    assert np.isfinite(far).all()


def test_flat_fallback_and_bad_input():
    empty = estimate_ground(np.zeros((0, 4), dtype=np.float32))
    assert isinstance(empty, GroundModel)
    assert empty.height_at(np.array([1.0, 2.0])) == pytest.approx(-1.73)
    with pytest.raises(InputError):
        estimate_ground(np.zeros((10, 2)))
    nan = np.full((5, 4), np.nan, dtype=np.float32)
    assert np.isfinite(estimate_ground(nan).height_at(np.array([0.0, 0.0])))


def test_params_change_the_grid():
    pts = _ground_grid(np.random.default_rng(4))
    fine = estimate_ground(pts, GroundParams(cell=0.25))
    assert fine.cell == 0.25
    assert fine.heights.shape[0] > estimate_ground(pts).heights.shape[0]


def test_ransac_plane_with_outliers():
    rng = np.random.default_rng(5)
    xy = rng.uniform(-5, 5, size=(500, 2))
    z = -1.5 + 0.05 * xy[:, 0] - 0.02 * xy[:, 1] + rng.normal(0, 0.01, 500)
    outliers = np.column_stack([rng.uniform(-5, 5, (100, 2)), rng.uniform(0, 2, 100)])
    plane, inliers = fit_plane_ransac(np.vstack([np.column_stack([xy, z]), outliers]))
    assert inliers[:500].mean() > 0.95 and inliers[500:].mean() < 0.1
    assert plane_height_at(plane, np.array([2.0, 1.0])) == pytest.approx(-1.5 + 0.1 - 0.02, abs=0.02)
    assert fit_plane_ransac(np.zeros((2, 3)))[0] is None


def test_geometric_segmenter_is_registered_and_labels_ground():
    rng = np.random.default_rng(6)
    ground = _ground_grid(rng)
    car = _box_surface(rng, (12.0, 2.0), (4.2, 1.8, 1.5))
    pts = np.vstack([ground, car, [[np.nan, 0, 0]]]).astype(np.float32)
    seg = get_segmenter("geometric")
    assert seg.name == "geometric" and seg.version
    res = seg.segment(pts)
    assert res.class_ids.shape == (len(pts),) and res.class_ids.dtype == np.int8
    assert res.confidence.shape == (len(pts),)
    assert np.mean(res.class_ids[: len(ground)] == BACKGROUND) > 0.99
    assert np.mean(res.class_ids[len(ground):-1] == UNKNOWN_FOREGROUND) > 0.98
    assert res.class_ids[-1] == BACKGROUND  # not finite
    assert isinstance(res.ground, GroundModel)
    with pytest.raises(InputError):
        seg.segment(np.zeros(5))


def test_the_map_reaches_as_far_as_the_scanner():
    """A highway scanner sees the road 150 m ahead; the map follows a rising road that far (a map
    cut at 90 m put a far car on the road as it was at 90 m, here 1.2 m too low)."""
    rng = np.random.default_rng(3)
    rising = _ground_grid(rng, extent=150.0, step=0.5, z_of=lambda x, y: -1.73 + 0.03 * x)
    model = estimate_ground(rising.astype(np.float32))
    assert model.height_at(np.array([[130.0, 0.0]]))[0] == pytest.approx(-1.73 + 0.03 * 130.0, abs=0.1)
    cut = estimate_ground(rising.astype(np.float32), GroundParams(max_range=90.0))  # a fixed reach still holds
    assert cut.height_at(np.array([[130.0, 0.0]]))[0] == pytest.approx(-1.73 + 0.03 * 90.0, abs=0.1)
