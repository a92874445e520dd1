"""The guided search's free-space cue: a box must not reach toward the sensor past the object's
visible face, since the beams that met the face passed through that space."""

from __future__ import annotations

import numpy as np
import pytest

from sane.tracking import TrackingParams
from sane.tracking.search import greedy_search


def _rear_face(x: float = 15.0, width: float = 1.8, height: float = 1.5, n: int = 12):
    """The points of a car's rear face seen end-on from the sensor: a vertical sheet at ``x``."""
    y, z = np.meshgrid(np.linspace(-width / 2 + 0.05, width / 2 - 0.05, n), np.linspace(-1.2, -1.5 + height, n))
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


def _scene(face):
    """The face and the road around it (the search tells the ground by the low points)."""
    gx, gy = np.meshgrid(np.arange(8.0, 25.0, 0.25), np.arange(-4.0, 4.0, 0.25))
    road = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -1.5)])
    return np.vstack([face, road])


def _front_gap(box, pts) -> float:
    """How far the box goes on in front of the face toward the sensor (the face lies along y)."""
    return float(pts[:, 0].min() - (box[0] - box[3] / 2.0))


def test_a_box_pushed_toward_the_sensor_moves_back_onto_the_face():
    pts = _rear_face()
    scene = _scene(pts)
    # the box holds every point of the face, but starts 0.9 m toward the sensor
    start = np.array([15.0 + 2.1 - 0.9, 0.0, -0.75, 4.2, 1.8, 1.5, 0.0])
    assert _front_gap(start, pts) == pytest.approx(0.9)
    paper = greedy_search(scene, start, TrackingParams(front_gap_tolerance=float("inf")))
    assert paper.count == pts.shape[0] and np.allclose(paper.box, start)  # equal counts: it stays
    res = greedy_search(scene, start, TrackingParams())
    assert res.count == pts.shape[0] and not res.fell_back
    assert _front_gap(res.box, pts) <= TrackingParams().front_gap_tolerance + 0.05
    assert res.box[0] > start[0]  # it moved away from the sensor, along its length
    assert res.box[1] == pytest.approx(0.0, abs=0.15) and res.box[3:6].tolist() == start[3:6].tolist()


def test_a_box_on_its_face_is_left_alone():
    pts = _rear_face()
    start = np.array([15.0 + 2.1 - 0.1, 0.0, -0.75, 4.2, 1.8, 1.5, 0.0])  # a reference's loose 0.1 m
    res = greedy_search(_scene(pts), start, TrackingParams())
    assert _front_gap(res.box, pts) == pytest.approx(0.1, abs=0.05)
    assert res.count == pts.shape[0]


def test_the_count_still_comes_first():
    # a box that holds more points wins even with a larger front gap
    pts = _rear_face()
    start = np.array([15.0 + 2.1 - 0.9, 1.2, -0.75, 4.2, 1.8, 1.5, 0.0])  # off to one side: half the face
    res = greedy_search(_scene(pts), start, TrackingParams())
    assert res.count == pts.shape[0]
