"""A carried box's height follows its points (``sane.tracking.height``): the top rises to the roof
points above it, the bottom stays, one stray point or a branch above moves nothing, it never
shrinks, and copy and locked boxes stay exactly as given."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import rotation_z
from sane.tracking import TrackingParams, carry_to_end, track_next_frame
from sane.tracking.height import follow_top

GROUND = -1.7
VAN = np.array([14.0, 3.0, GROUND + 1.0, 5.0, 2.0, 2.0, 0.3])  # the object itself: 2.00 m tall
BOXED = VAN.copy()  # the worker's box: 1.90 m tall, its bottom on the ground
BOXED[5] = 1.9
BOXED[2] = GROUND + 0.95


def _van_points(box=VAN, n=3000, seed=0, roof=True, ground=True) -> np.ndarray:
    """A van's scan: its sides, and its roof (a layer of points at the top) when ``roof``."""
    rng = np.random.default_rng(seed)
    l, w, h = box[3:6]
    local = rng.uniform([-l / 2, -w / 2, -h / 2 + 0.3], [l / 2, w / 2, h / 2], size=(n, 3))
    side = rng.integers(0, 2, n)
    local[side == 0, 1] = np.sign(local[side == 0, 1]) * w / 2 * 0.98
    local[side == 1, 0] = np.sign(local[side == 1, 0]) * l / 2 * 0.98
    if roof:
        top = rng.uniform([-l / 2, -w / 2], [l / 2, w / 2], size=(400, 2))
        local = np.vstack([local, np.column_stack([top * 0.98, np.full(400, h / 2 - 0.005)])])
    else:
        local = local[local[:, 2] < h / 2 - 0.3]  # the top 0.3 m not seen (the beams pass over it)
    pts = local @ rotation_z(box[6]).T + box[:3]
    if ground:
        g = np.column_stack([rng.uniform(box[0] - 10, box[0] + 10, 3000), rng.uniform(box[1] - 10, box[1] + 10, 3000),
                             np.full(3000, GROUND)])
        pts = np.vstack([pts, g])
    return np.column_stack([pts, np.zeros(len(pts))]).astype(np.float32)


def _bottom(b):
    return b[2] - b[5] / 2


@pytest.mark.parametrize("method", ["motion", "guided"])
def test_a_carried_box_grows_to_the_roof_points_above_it(method):
    out = track_next_frame(BOXED[None], None, _van_points(), method=method)[0]
    assert out[5] == pytest.approx(2.0, abs=0.02)  # the roof, not the 1.90 it was given
    assert _bottom(out) == pytest.approx(_bottom(BOXED), abs=1e-9)  # the bottom stays on the ground


def test_copy_and_locked_boxes_stay_as_given():
    pts = _van_points()
    np.testing.assert_array_equal(track_next_frame(BOXED[None], None, pts, method="copy")[0], BOXED)
    other = BOXED.copy()
    other[1] += 20.0
    out = track_next_frame(np.vstack([BOXED, other]), None, pts, locked=[0], method="guided")
    np.testing.assert_array_equal(out[0], BOXED)


def test_switched_off_the_height_is_the_one_given():
    params = TrackingParams(height_follows_points=False)
    out = track_next_frame(BOXED[None], None, _van_points(), params=params, method="guided")[0]
    assert out[5] == BOXED[5]


def test_it_never_shrinks():
    tall = BOXED.copy()
    tall[5] = 2.3  # taller than the points show on this frame (its roof not seen here)
    tall[2] = GROUND + 1.15
    out = track_next_frame(tall[None], None, _van_points(roof=False), method="guided")[0]
    assert out[5] == tall[5] and out[2] == pytest.approx(tall[2])


def test_one_stray_point_above_moves_nothing():
    pts = _van_points(roof=False)  # nothing above the box ...
    stray = np.array([[VAN[0], VAN[1], _bottom(BOXED) + 1.95, 0.0]], dtype=np.float32)  # ... but one point
    out, raised = follow_top(np.vstack([pts, stray]), BOXED[None])
    assert not raised[0] and out[0, 5] == BOXED[5]
    # with the roof there too, one stray point higher still does not set the top
    roof = _van_points()
    higher = np.array([[VAN[0], VAN[1], _bottom(BOXED) + 2.2, 0.0]], dtype=np.float32)
    out, raised = follow_top(np.vstack([roof, higher]), BOXED[None])
    assert raised[0] and out[0, 5] == pytest.approx(2.0, abs=0.02)


def test_a_branch_above_the_roof_is_no_part_of_it():
    low = VAN.copy()
    low[5], low[2] = 1.6, GROUND + 0.8  # a car whose box fits it
    rng = np.random.default_rng(5)
    branch = np.column_stack([rng.uniform(low[0] - 1, low[0] + 1, 50), rng.uniform(low[1] - 0.5, low[1] + 0.5, 50),
                              np.full(50, GROUND + 2.05), np.zeros(50)]).astype(np.float32)  # 0.45 m over its roof
    out, raised = follow_top(np.vstack([_van_points(low), branch]), low[None])
    assert not raised[0] and out[0, 5] == low[5]


def test_it_rises_at_most_height_max_rise_a_frame():
    low = BOXED.copy()
    low[5], low[2] = 1.2, GROUND + 0.6  # far too low: 0.8 m of the van above it
    out, _ = follow_top(_van_points(), low[None], TrackingParams(height_max_rise=0.5))
    assert out[0, 5] <= 1.2 + 0.5 + 1e-9 and out[0, 5] > 1.5


def test_carry_to_the_end_keeps_the_tallest_it_saw():
    frames = [{"points": _van_points(seed=1)}, {"points": _van_points(seed=2, roof=False)},
              {"points": _van_points(seed=3, roof=False)}]
    res = carry_to_end(BOXED[None], frames, method="guided")
    heights = res.track_boxes(0)[:, 5]
    assert heights.size == 3 and np.allclose(heights, 2.0, atol=0.02)  # grown on the first, kept on the others


def test_a_person_or_rider_keeps_its_height():
    """No vehicle's faces (shorter than heading_min_length): a head or a raised arm above the box is
    no roof, and a box that only rises would climb frame by frame."""
    rider = np.array([10.0, -2.0, GROUND + 0.85, 1.7, 0.6, 1.7, 0.0])
    rng = np.random.default_rng(5)
    body = rng.uniform([-0.8, -0.25, -0.55], [0.8, 0.25, 0.85], size=(300, 3))
    arm = rng.uniform([-0.1, -0.1, 0.86], [0.1, 0.1, 1.1], size=(20, 3))  # a raised arm above the box
    pts = np.vstack([body, arm]) + rider[:3]
    out, raised = follow_top(pts, rider[None])
    assert not raised.any() and np.array_equal(out[0], rider)
    long = rider.copy()
    long[3] = TrackingParams().heading_min_length  # the same points, over a vehicle's length: raised
    assert follow_top(pts, long[None])[1].all()
