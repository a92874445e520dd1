"""Algorithm 1 (denoising weight penalty): the vectorised version equals the paper's loop."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import points_in_box
from sane.segmentation.weights import DEFAULT_PARAMS, denoise_weights

NO, NW, W, ZO = 0.6, 5.0, 2.0, 0.2


def paper_loop(points, boxes, nO, nW, w, zO, default=1.0):
    """Algorithm 1 line by line: for obj: I_in; dims += nO; I_out; W[I_out]=nW; W[I_in & z>zMin]=w."""
    weights = np.full(points.shape[0], default, dtype=np.float32)
    for box in np.asarray(boxes, dtype=np.float64).reshape(-1, 7):
        i_in = points_in_box(points[:, :3], box)
        big = box.copy()
        big[3:6] += nO
        i_out = points_in_box(points[:, :3], big)
        weights[i_out] = nW
        if i_in.any():
            z_min = points[i_in, 2].min() + zO
            weights[i_in & (points[:, 2] > z_min)] = w
    return weights


def pts(*rows):
    a = np.zeros((len(rows), 4), dtype=np.float32)
    a[:, :3] = np.asarray(rows, dtype=np.float32)
    return a


UNIT = np.array([[0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0]])  # x, y, z in [-1, 1]


def test_one_box_every_case():
    p = pts(
        (0.0, 0.0, -0.9),  # inside, the lowest point: zMin = -0.9 + 0.2 = -0.7
        (0.5, 0.0, -0.8),  # inside, below zMin: ground contact -> nW
        (0.0, 0.5, 0.5),  # inside, above zMin -> w
        (1.2, 0.0, 0.0),  # outside, within nO / 2 = 0.3 of the face -> nW
        (0.0, 0.0, 1.25),  # above the top, within the shell -> nW
        (1.4, 0.0, 0.0),  # outside the enlarged box -> default
        (10.0, 0.0, 0.0),  # far away -> default
    )
    got = denoise_weights(p, UNIT, NO, NW, W, ZO)
    np.testing.assert_array_equal(got, np.array([NW, NW, W, NW, NW, 1.0, 1.0], dtype=np.float32))
    assert got.dtype == np.float32 and got.shape == (7,)


def test_no_is_added_to_each_dimension():
    """Line 4: dimensions + nO, i.e. nO / 2 on every side (not nO on every side)."""
    p = pts((1.0 + 0.25, 0.0, 0.0), (1.0 + 0.35, 0.0, 0.0))
    got = denoise_weights(p, UNIT, nO=0.6, nW=NW, w=W, zO=ZO)
    np.testing.assert_array_equal(got, [NW, 1.0])


def test_default_and_zo():
    p = pts((0.0, 0.0, -1.0), (0.0, 0.0, -0.5), (0.0, 0.0, 0.6))
    got = denoise_weights(p, UNIT, NO, NW, W, zO=0.55, default=0.25)
    # zMin = -1.0 + 0.55 = -0.45: only the top point is above it
    np.testing.assert_array_equal(got, [NW, NW, W])
    far = denoise_weights(pts((20.0, 0.0, 0.0)), UNIT, NO, NW, W, ZO, default=0.25)
    np.testing.assert_array_equal(far, [0.25])


def test_overlapping_boxes_later_object_wins():
    a = [0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0]
    b = [2.1, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0]  # its shell reaches x >= 0.8: into box a
    p = pts((0.9, 0.0, 0.5), (-0.9, 0.0, -0.9), (2.1, 0.0, -0.9))
    ab = denoise_weights(p, [a, b], NO, NW, W, ZO)
    ba = denoise_weights(p, [b, a], NO, NW, W, ZO)
    # in a's interior (w) and b's shell (nW): the later object decides
    assert ab[0] == NW and ba[0] == W
    np.testing.assert_array_equal(ab, paper_loop(p, [a, b], NO, NW, W, ZO))
    np.testing.assert_array_equal(ba, paper_loop(p, [b, a], NO, NW, W, ZO))


def test_empty_box_only_sets_its_shell():
    empty = [5.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0]
    p = pts((6.2, 0.0, 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, -0.9))  # shell of the empty box; box UNIT
    got = denoise_weights(p, np.vstack([UNIT, [empty]]), NO, NW, W, ZO)
    np.testing.assert_array_equal(got, [NW, W, NW])
    only_empty = denoise_weights(p[:1], [empty], NO, NW, W, ZO)
    np.testing.assert_array_equal(only_empty, [NW])


def test_no_boxes_no_points():
    p = pts((0.0, 0.0, 0.0))
    np.testing.assert_array_equal(denoise_weights(p, np.zeros((0, 7))), [1.0])
    assert denoise_weights(np.zeros((0, 4), np.float32), UNIT).shape == (0,)


def test_rotated_box():
    box = [[0.0, 0.0, 0.0, 4.0, 1.0, 2.0, np.pi / 2]]  # long along y after the rotation
    p = pts((0.0, 1.8, 0.5), (1.8, 0.0, 0.5), (0.0, 0.0, -0.99), (0.0, 0.0, 0.5))
    got = denoise_weights(p, box, NO, NW, W, ZO)
    np.testing.assert_array_equal(got, [W, 1.0, NW, W])


@pytest.mark.parametrize("seed", range(5))
def test_random_scenes_match_the_paper_loop(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 7))
    boxes = np.column_stack([
        rng.uniform(-4, 4, (m, 2)), rng.uniform(-0.5, 0.5, m),
        rng.uniform(0.5, 4, (m, 3)), rng.uniform(-np.pi, np.pi, m),
    ])
    p = np.zeros((3000, 4), dtype=np.float32)
    p[:, :3] = rng.uniform([-6, -6, -2.5], [6, 6, 2.5], (3000, 3))
    params = dict(nO=float(rng.uniform(0, 1)), nW=float(rng.uniform(1, 6)),
                  w=float(rng.uniform(0.5, 3)), zO=float(rng.uniform(0, 0.5)))
    got = denoise_weights(p, boxes, **params)
    np.testing.assert_array_equal(got, paper_loop(p, boxes, **params))


def test_default_params_are_documented():
    import sane.segmentation.weights as mod

    for k, v in DEFAULT_PARAMS.items():
        assert f"``{k} = {v:g}" in mod.__doc__
