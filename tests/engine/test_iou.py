"""Rotated BEV and 3D IoU: hand cases, shapely as the oracle, and geometric properties."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane import iou as iou_mod
from sane.boxes import bev_corners, wrap_yaw
from sane.errors import InputError
from sane.iou import (
    bev_intersection_area_matrix,
    bev_iou,
    bev_iou_matrix,
    bev_iou_paired,
    boxes_overlap,
    iou_3d,
    iou_3d_matrix,
    iou_3d_paired,
)

PI = math.pi


def box(x=0.0, y=0.0, l=2.0, w=2.0, yaw=0.0, z=0.0, h=1.0):
    return np.array([x, y, z, l, w, h, yaw], dtype=np.float64)


def shapely_iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The oracle: exact polygon overlay by GEOS."""
    pa = shapely.polygons(bev_corners(a))
    pb = shapely.polygons(bev_corners(b))
    inter = shapely.area(shapely.intersection(pa[:, None], pb[None, :]))
    union = shapely.area(pa)[:, None] + shapely.area(pb)[None, :] - inter
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=(inter > 0) & (union > 0))
    return out


def exact_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Second referee, exact rational arithmetic on the float corners: clip B by A's edges."""
    pa = [tuple(map(Fraction, map(float, p))) for p in bev_corners(a)[0]]
    poly = [tuple(map(Fraction, map(float, p))) for p in bev_corners(b)[0]]

    def area(pts):
        n = len(pts)
        return sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1]
                   for i in range(n)) / 2

    for k in range(4):
        (x0, y0), (x1, y1) = pa[k], pa[(k + 1) % 4]
        side = [(x1 - x0) * (p[1] - y0) - (y1 - y0) * (p[0] - x0) for p in poly]
        out = []
        for i in range(len(poly)):
            j = (i + 1) % len(poly)
            if side[i] >= 0:
                out.append(poly[i])
            if side[i] * side[j] < 0:
                t = side[i] / (side[i] - side[j])
                out.append((poly[i][0] + t * (poly[j][0] - poly[i][0]),
                            poly[i][1] + t * (poly[j][1] - poly[i][1])))
        poly = out
        if not poly:
            return 0.0
    inter = area(poly)
    pb = [tuple(map(Fraction, map(float, p))) for p in bev_corners(b)[0]]
    union = area(pa) + area(pb) - inter
    return float(inter / union) if inter > 0 else 0.0


def assert_matches_oracle(a: np.ndarray, b: np.ndarray, ours: np.ndarray, tol: float = 1e-9):
    """ours[n] = IoU(a[n], b[n]) within tol of shapely; where GEOS is off, of the exact value.

    GEOS (3.14) mis-nodes some touching or identical rectangles with nearly collinear edges
    (answering 1 for boxes that only touch, or 0 for the same rectangle written with l and w
    swapped); the exact rational referee settles those pairs.
    """
    ref = np.diag(shapely_iou_matrix(a, b)) if len(a) else np.zeros(0)
    for n in np.flatnonzero(np.abs(ours - ref) > tol):
        assert abs(ours[n] - exact_iou(a[n], b[n])) <= tol, (a[n], b[n], ours[n], ref[n])


def random_boxes(rng, n, spread=4.0, size=(0.2, 6.0)):
    b = np.zeros((n, 7))
    b[:, :2] = rng.uniform(-spread, spread, (n, 2))
    b[:, 2] = rng.uniform(-1, 1, n)
    b[:, 3:6] = rng.uniform(size[0], size[1], (n, 3))
    b[:, 6] = rng.uniform(-PI, PI, n)
    return b


# --- hand cases ------------------------------------------------------------------------------


def test_identical_boxes_are_exactly_one():
    assert bev_iou(box(), box()) == 1.0
    b = box(12.3, -4.5, 4.2, 1.8, 1.234)
    assert bev_iou(b, b) == 1.0
    assert iou_3d(b, b) == 1.0


def test_disjoint_boxes_are_zero():
    assert bev_iou(box(), box(x=10.0)) == 0.0
    assert bev_iou(box(yaw=0.7), box(x=3.0, yaw=-0.2)) == 0.0  # circles overlap, boxes don't


def test_half_overlap():
    # 2x2 squares shifted by 1: intersection 2, union 6; shares two collinear edges
    assert bev_iou(box(), box(x=1.0)) == pytest.approx(1.0 / 3.0, abs=1e-15)
    assert bev_iou(box(), box(y=-1.0)) == pytest.approx(1.0 / 3.0, abs=1e-15)


def test_half_overlap_rotated_shared_edges():
    yaw = 0.3
    shift = np.array([math.cos(yaw), math.sin(yaw)])
    a = box(5.0, 7.0, yaw=yaw)
    b = box(5.0 + shift[0], 7.0 + shift[1], yaw=yaw)
    assert bev_iou(a, b) == pytest.approx(1.0 / 3.0, abs=1e-12)


def test_square_rotated_45_degrees():
    # a square of side s and its 45-degree turn meet in a regular octagon of area 2 s^2 (sqrt2 - 1)
    inter = 2 * 4.0 * (math.sqrt(2) - 1)
    expected = inter / (8.0 - inter)
    assert bev_iou(box(), box(yaw=PI / 4)) == pytest.approx(expected, abs=1e-14)
    area = bev_intersection_area_matrix(box(), box(yaw=PI / 4))
    assert area[0, 0] == pytest.approx(inter, abs=1e-14)


def test_cross():
    # two 4x1 bars crossing at right angles: intersection 1, union 7
    assert bev_iou(box(l=4, w=1), box(l=4, w=1, yaw=PI / 2)) == pytest.approx(1 / 7, abs=1e-15)


def test_containment():
    big, small = box(l=6, w=4), box(0.5, 0.3, l=2, w=1, yaw=0.4)
    assert bev_iou(big, small) == pytest.approx(2.0 / 24.0, abs=1e-15)
    assert bev_iou(small, big) == pytest.approx(2.0 / 24.0, abs=1e-15)
    # containment with a shared edge
    assert bev_iou(box(l=4, w=2), box(x=1.0, l=2, w=2)) == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("yaw", [0.0, 0.3, PI / 2, -2.0, PI / 4])
def test_touching_edge_and_corner_is_zero(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    a = box(1.0, 2.0, l=4, w=2, yaw=yaw)
    along = box(1.0 + 4 * c, 2.0 + 4 * s, l=4, w=2, yaw=yaw)  # end to end
    beside = box(1.0 - 2 * s, 2.0 + 2 * c, l=4, w=2, yaw=yaw)  # side by side
    corner = box(1.0 + 4 * c - 2 * s, 2.0 + 4 * s + 2 * c, l=4, w=2, yaw=yaw)
    for other in (along, beside, corner):
        assert bev_iou(a, other) == 0.0
        assert bev_iou(other, a) == 0.0
        assert not boxes_overlap(a, other)[0, 0]


def test_touching_rotated_box_corner_on_edge():
    # a diamond whose corner lies exactly on the square's edge
    a = box()
    diamond = box(x=1.0 + math.sqrt(2) / 2, l=1.0, w=1.0, yaw=PI / 4)
    assert bev_iou(a, diamond) == pytest.approx(0.0, abs=1e-12)


def test_zero_size_boxes_give_zero_without_nan():
    cases = [
        (box(l=0.0), box()),
        (box(), box(w=0.0)),
        (box(l=0.0, w=0.0), box(l=0.0, w=0.0)),
        (box(l=0.0), box(l=0.0)),
        (box(l=0.0, w=3.0, yaw=0.3), box(l=0.0, w=3.0, yaw=-0.3)),
    ]
    with np.errstate(all="raise"):
        for a, b in cases:
            assert bev_iou(a, b) == 0.0
            assert iou_3d(a, b) == 0.0
    assert iou_3d(box(h=0.0), box(h=0.0)) == 0.0
    m = bev_iou_matrix(np.stack([box(l=0.0), box(w=0.0)]), np.stack([box(), box(l=0.0)]))
    assert np.array_equal(m, np.zeros((2, 2)))
    # only zero-size boxes: the prune finds nothing and the matrix is all zero
    zeros = np.zeros((5, 7))
    assert np.array_equal(bev_iou_matrix(zeros, zeros), np.zeros((5, 5)))


@pytest.mark.parametrize("yaw", [0.0, 0.5, -1.2, PI / 2, -PI, 3.0])
def test_yaw_plus_pi_is_the_same_rectangle(yaw):
    a = box(3.0, -1.0, l=4.5, w=1.7, yaw=yaw)
    flipped = a.copy()
    flipped[6] = wrap_yaw(yaw + PI)
    assert bev_iou(a, flipped) == pytest.approx(1.0, abs=1e-12)
    other = box(4.0, -0.2, l=3.0, w=2.5, yaw=0.9)
    assert bev_iou(flipped, other) == pytest.approx(bev_iou(a, other), abs=1e-12)


def test_tiny_rotation_is_continuous():
    for eps in (1e-16, 1e-13, 1e-10, 1e-7):
        assert bev_iou(box(l=4, w=2), box(x=1.0, l=4, w=2, yaw=eps)) == pytest.approx(
            3.0 / 5.0, abs=1e-6
        )


# --- 3D --------------------------------------------------------------------------------------


def test_3d_vertically_disjoint_is_zero():
    assert iou_3d(box(z=0.0, h=1.0), box(z=2.0, h=1.0)) == 0.0
    assert iou_3d(box(z=0.0, h=1.0), box(z=1.0, h=1.0)) == 0.0  # touching faces
    assert bev_iou(box(z=0.0, h=1.0), box(z=2.0, h=1.0)) == 1.0


def test_3d_same_footprint_half_height():
    assert iou_3d(box(z=0.0, h=2.0), box(z=-0.5, h=1.0)) == pytest.approx(0.5, abs=1e-15)
    assert iou_3d(box(z=0.0, h=2.0), box(z=0.5, h=1.0)) == pytest.approx(0.5, abs=1e-15)


def test_3d_combines_bev_and_height():
    a, b = box(z=0.0, h=2.0), box(x=1.0, z=1.0, h=2.0)  # BEV inter 2, z overlap 1
    inter = 2.0 * 1.0
    assert iou_3d(a, b) == pytest.approx(inter / (8.0 + 8.0 - inter), abs=1e-15)


def test_3d_matrix_matches_pairwise():
    rng = np.random.default_rng(3)
    a, b = random_boxes(rng, 30), random_boxes(rng, 25)
    m = iou_3d_matrix(a, b)
    for i in range(len(a)):
        for j in range(len(b)):
            assert m[i, j] == pytest.approx(iou_3d(a[i], b[j]), abs=1e-15)
    assert np.allclose(iou_3d_paired(a[:25], b), np.diag(m[:25]), atol=1e-15, rtol=0)
    assert np.all((m >= 0) & (m <= 1))


# --- against shapely ---------------------------------------------------------------------------


def test_matches_shapely_on_random_boxes():
    rng = np.random.default_rng(0)
    a, b = random_boxes(rng, 200), random_boxes(rng, 150)
    ours = bev_iou_matrix(a, b)
    ref = shapely_iou_matrix(a, b)
    assert np.count_nonzero(ref) > 1000  # the test really exercises overlaps
    assert np.max(np.abs(ours - ref)) <= 1e-9


def test_matches_shapely_on_near_degenerate_pairs():
    """Perturbations of a box by tiny angles, quarter turns, shared edges and flips."""
    rng = np.random.default_rng(1)
    base = random_boxes(rng, 60)
    variants = []
    for d_yaw in (0.0, 1e-15, 1e-9, PI / 2, PI, -PI / 2, PI / 2 + 1e-12):
        v = base.copy()
        v[:, 6] = wrap_yaw(v[:, 6] + d_yaw)
        variants.append(v)
    shifted = base.copy()  # slide along the heading by exactly half a length: shared long edges
    shifted[:, 0] += np.cos(base[:, 6]) * base[:, 3] / 2
    shifted[:, 1] += np.sin(base[:, 6]) * base[:, 3] / 2
    variants.append(shifted)
    b = np.concatenate(variants)
    a = np.tile(base, (len(variants), 1))
    assert_matches_oracle(a, b, bev_iou_paired(a, b))


def test_same_rectangle_written_two_ways_and_touching_twins():
    """Cases GEOS 3.14 gets wrong (0 instead of 1, and 1 instead of 0); exact arithmetic agrees
    with us."""
    a = box(27.241299315558564, 2.040419637478095, l=12.0, w=0.5, yaw=1.5707963277948966)
    same = box(27.241299315558564, 2.040419637478095, l=0.5, w=12.0, yaw=1.0000000827403710e-09)
    beside = same.copy()
    beside[0] -= 0.5  # side by side with a, sharing a long edge
    assert bev_iou(a, same) == pytest.approx(1.0, abs=1e-12)
    assert bev_iou(a, same) == pytest.approx(exact_iou(a[None], same[None]), abs=1e-12)
    assert bev_iou(a, beside) == 0.0
    assert exact_iou(a[None], beside[None]) == pytest.approx(0.0, abs=1e-15)
    flipped = box(1.0, 2.0, l=1.0, w=2.0, yaw=-3.141592652589793)
    quarter = box(1.0, 2.0, l=2.0, w=1.0, yaw=1.5707963277948966)
    assert bev_iou(flipped, quarter) == pytest.approx(1.0, abs=1e-9)


def test_scene_scale_matrix_matches_shapely_and_dense_prune(monkeypatch):
    """A sparse 80 m scene takes the grid-join path; it must find every overlapping pair."""
    rng = np.random.default_rng(2)
    a = random_boxes(rng, 400, spread=40.0, size=(0.3, 10.0))
    b = np.concatenate([a[:200] + rng.normal(0, 0.3, (200, 7)) * [1, 1, 0, 0, 0, 0, 1],
                        random_boxes(rng, 200, spread=40.0, size=(0.3, 10.0))])
    b[:, 3:6] = np.abs(b[:, 3:6])
    ours = bev_iou_matrix(a, b)
    assert np.max(np.abs(ours - shapely_iou_matrix(a, b))) <= 1e-9
    # the same with the dense prune and with tiny chunks: identical results
    monkeypatch.setattr(iou_mod, "_DENSE_PAIRS", 10**12)
    assert np.array_equal(bev_iou_matrix(a, b), ours)
    monkeypatch.setattr(iou_mod, "_DENSE_PAIRS", 0)
    monkeypatch.setattr(iou_mod, "_PAIR_CHUNK", 7)
    monkeypatch.setattr(iou_mod, "_PRUNE_BLOCK", 1000)
    assert np.array_equal(bev_iou_matrix(a, b), ours)


def test_grid_prune_finds_the_dense_candidates(monkeypatch):
    """Candidate pairs of the grid join equal those of the all-pairs circle test."""
    rng = np.random.default_rng(5)
    for spread, size in ((1.0, (0.1, 1.0)), (100.0, (0.1, 3.0)), (30.0, (0.0, 20.0))):
        a = iou_mod.as_boxes(random_boxes(rng, 300, spread=spread, size=size))
        b = iou_mod.as_boxes(random_boxes(rng, 200, spread=spread, size=size))
        a[:50, :2] = np.round(a[:50, :2])  # centres on cell-ish boundaries
        b[:50, :2] = np.round(b[:50, :2])

        def pairs(a, b):
            return {(int(i), int(j)) for ii, jj in iou_mod._candidate_blocks(a, b)
                    for i, j in zip(ii, jj)}

        monkeypatch.setattr(iou_mod, "_DENSE_PAIRS", 0)
        grid = pairs(a, b)
        monkeypatch.setattr(iou_mod, "_DENSE_PAIRS", 10**12)
        dense = pairs(a, b)
        assert grid == dense


def test_large_matrix_is_cheap_and_bounded():
    rng = np.random.default_rng(4)
    a = random_boxes(rng, 1000, spread=40.0, size=(0.5, 5.0))
    m = bev_iou_matrix(a)
    assert m.shape == (1000, 1000)
    assert np.allclose(np.diag(m), 1.0, atol=1e-12, rtol=0)
    assert np.allclose(m, m.T, atol=1e-12, rtol=0)


# --- overlap test and API ------------------------------------------------------------------


def test_boxes_overlap():
    a = np.stack([box(), box(x=2.0), box(x=1.5), box(x=10.0)])
    ov = boxes_overlap(a)
    expected = np.array(
        [
            [False, False, True, False],  # 0 touches 1, overlaps 2
            [False, False, True, False],
            [True, True, False, False],
            [False, False, False, False],
        ]
    )
    assert np.array_equal(ov, expected)
    assert boxes_overlap(a, a).diagonal().all()
    # tol: a sliver of 0.01 m^2 counts only below the tolerance
    sliver = box(x=1.995)
    assert boxes_overlap(box(), sliver, tol=1e-3)[0, 0]
    assert not boxes_overlap(box(), sliver, tol=0.1)[0, 0]
    assert boxes_overlap(np.zeros((0, 7)), a).shape == (0, 4)


def test_empty_inputs():
    assert bev_iou_matrix(np.zeros((0, 7)), np.zeros((3, 7))).shape == (0, 3)
    assert iou_3d_matrix(np.zeros((2, 7)), np.zeros((0, 7))).shape == (2, 0)
    assert bev_iou_paired(np.zeros((0, 7)), np.zeros((0, 7))).shape == (0,)


def test_bad_input_raises_input_error():
    with pytest.raises(InputError):
        bev_iou(np.stack([box(), box()]), box())
    with pytest.raises(InputError):
        bev_iou(box()[:6], box())
    nan = box()
    nan[0] = np.nan
    with pytest.raises(InputError):
        bev_iou_matrix(nan, box())
    with pytest.raises(InputError):
        bev_iou(box(l=-1.0), box())
    with pytest.raises(InputError):
        bev_iou_paired(np.zeros((2, 7)), np.zeros((3, 7)))


# --- properties ------------------------------------------------------------------------------

coord = st.floats(-30.0, 30.0, allow_nan=False)
size = st.one_of(st.just(0.0), st.floats(0.01, 8.0))
angle = st.floats(-4.0, 4.0, allow_nan=False)
boxes_st = st.builds(
    lambda x, y, l, w, yaw: box(x, y, l, w, yaw),
    coord, coord, size, size, angle,
)
# pairs that are close, so most of them overlap
near_pairs = st.builds(
    lambda a, dx, dy, l, w, yaw: (a, box(a[0] + dx, a[1] + dy, l, w, yaw)),
    boxes_st,
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    size,
    size,
    st.one_of(angle, st.sampled_from([0.0, PI / 2, PI, -PI / 2, PI / 4])),
)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(near_pairs)
def test_property_range_and_symmetry(pair):
    a, b = pair
    ab, ba = bev_iou(a, b), bev_iou(b, a)
    assert 0.0 <= ab <= 1.0
    assert abs(ab - ba) <= 1e-9
    assert 0.0 <= iou_3d(a, b) <= 1.0


@SETTINGS
@given(boxes_st)
def test_property_self_iou_is_one(a):
    expected = 1.0 if a[3] * a[4] > 0 else 0.0
    assert bev_iou(a, a) == expected


@SETTINGS
@given(near_pairs)
def test_property_matches_shapely(pair):
    a, b = pair
    assert_matches_oracle(a[None], b[None], np.array([bev_iou(a, b)]))


@SETTINGS
@given(near_pairs, angle, coord, coord)
def test_property_rigid_motion_invariance(pair, phi, tx, ty):
    a, b = pair
    c, s = math.cos(phi), math.sin(phi)

    def move(bx):
        out = bx.copy()
        out[0] = c * bx[0] - s * bx[1] + tx * 10
        out[1] = s * bx[0] + c * bx[1] + ty * 10
        out[6] = wrap_yaw(bx[6] + phi)
        return out

    assert abs(bev_iou(move(a), move(b)) - bev_iou(a, b)) <= 1e-9


@SETTINGS
@given(near_pairs)
def test_property_yaw_plus_pi(pair):
    a, b = pair
    fa, fb = a.copy(), b.copy()
    fa[6] = wrap_yaw(a[6] + PI)
    fb[6] = wrap_yaw(b[6] - PI)
    base = bev_iou(a, b)
    assert abs(bev_iou(fa, b) - base) <= 1e-9
    assert abs(bev_iou(fa, fb) - base) <= 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(boxes_st, min_size=1, max_size=12), st.lists(boxes_st, min_size=1, max_size=12))
def test_property_matrix_agrees_with_pairwise(la, lb):
    a, b = np.stack(la), np.stack(lb)
    m = bev_iou_matrix(a, b)
    m3 = iou_3d_matrix(a, b)
    for i in range(len(a)):
        for j in range(len(b)):
            assert abs(m[i, j] - bev_iou(a[i], b[j])) <= 1e-12
            assert abs(m3[i, j] - iou_3d(a[i], b[j])) <= 1e-12
