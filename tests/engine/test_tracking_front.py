"""A new box of a track takes its front from the track's other boxes, in the world frame."""

from __future__ import annotations

import numpy as np
import pytest

from sane.errors import InputError
from sane.tracking import track_front


def _box(yaw, x=10.0):
    return np.array([x, 2.0, -0.8, 4.2, 1.8, 1.5, yaw])


def _pose(yaw, tx=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    p = np.eye(4)
    p[:2, :2] = [[c, -s], [s, c]]
    p[0, 3] = tx
    return p


def test_a_box_against_the_track_is_turned_and_one_along_it_kept():
    track = np.stack([_box(0.1), _box(0.05, 12.0)])
    turned, did = track_front(_box(np.pi + 0.08), track)
    assert did and np.cos(turned[6] - 0.08) == pytest.approx(1.0)
    assert np.allclose(turned[:6], _box(0.0)[:6])  # only the yaw changes
    same, did = track_front(_box(0.12), track)
    assert not did and same[6] == pytest.approx(0.12)


def test_a_different_heading_line_is_left_alone():
    track = np.stack([_box(0.0)])
    box, did = track_front(_box(np.pi / 2 + 0.3), track)  # 120 degrees off: no one line
    assert not did and box[6] == pytest.approx(np.pi / 2 + 0.3)


def test_the_world_frame_decides():
    # the track was seen from a frame turned by 180 degrees (the ego vehicle drove the other way):
    # the same LiDAR yaw then faces the other way in the world
    track = np.stack([_box(0.0)])
    box, did = track_front(_box(0.0), track, [_pose(np.pi)], _pose(0.0))
    assert did and np.cos(box[6] - np.pi) == pytest.approx(1.0)
    box, did = track_front(_box(np.pi), track, [_pose(np.pi)], _pose(0.0, tx=50.0))  # a shift is no turn
    assert not did
    # a frame without a pose counts as the world's
    box, did = track_front(_box(np.pi), track, [None], None)
    assert did


def test_a_track_that_disagrees_with_itself_or_has_no_box_says_nothing():
    split = np.stack([_box(0.0), _box(np.pi)])
    box, did = track_front(_box(0.0), split)
    assert not did
    box, did = track_front(_box(1.0), np.zeros((0, 7)))
    assert not did and box[6] == pytest.approx(1.0)


def test_bad_poses_are_refused():
    track = np.stack([_box(0.0), _box(0.1)])
    with pytest.raises(InputError, match="poses"):
        track_front(_box(0.0), track, [_pose(0.0)])
    with pytest.raises(InputError, match="4x4"):
        track_front(_box(0.0), track, [np.eye(3), np.eye(4)])
    with pytest.raises(InputError, match="4x4"):
        track_front(_box(0.0), track[:1], [np.full((4, 4), np.nan)])
