"""Far objects on any scanner: the ground map's windows reach the road's rings (``road_ring_gap``),
so a far car is no ground, and a vehicle seen end-on gets its length along the line of sight."""

from __future__ import annotations

import numpy as np
import pytest

from sane.ground import GroundParams, estimate_ground, road_ring_gap
from sane.iou import bev_iou
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import OneClickParams, build_context, one_click
from sane.synthetic import scene_with_objects


def test_road_rings_lie_farther_apart_far_away():
    rings = [-24.0, -8.0, -4.0, -2.0, -1.0, 2.0]  # degrees; the +2 ring never meets the road
    gap = road_ring_gap(np.array([5.0, 30.0, 60.0, 200.0]), rings, 1.7)
    ranges = 1.7 / np.tan(np.deg2rad([24.0, 8.0, 4.0, 2.0, 1.0]))  # 3.8, 12.1, 24.3, 48.7, 97.4 m
    assert gap[0] == pytest.approx(ranges[1] - ranges[0])
    assert gap[1] == pytest.approx(ranges[3] - ranges[2]) and gap[2] == pytest.approx(ranges[4] - ranges[3])
    assert np.isinf(gap[3])  # beyond the last ring that meets the road: no road seen at all
    assert np.all(np.isinf(road_ring_gap(np.array([10.0]), [1.0, 3.0], 1.7)))


def _far_car_frame(beams: int):
    car = {"cls": "Car", "box": [-72.0, -3.0, 0, 4.6, 1.9, 1.55, 0.0]}  # behind, driving the sensor's way
    return scene_with_objects([car], beams=beams, max_range=150.0).frames[0]


RINGS = tuple(np.r_[np.linspace(-24.0, -2.0, 45), np.linspace(-1.8, 2.0, 16)])  # a 64-beam-like ladder


def _road_and_face(face_range: float = 75.0, height: float = 1.7) -> np.ndarray:
    """Each ring's road circle (sensor ``height`` above a flat road) and a far car's face seen at
    ``face_range`` behind: its upper body only (the low rings meet the road before it)."""
    e = np.deg2rad(np.array(RINGS))
    ranges = height / np.tan(-e[e < 0])
    az = np.deg2rad(np.arange(-180.0, 180.0, 0.2))
    r, a = np.meshgrid(ranges[ranges < 150.0], az)
    road = np.column_stack([r.ravel() * np.cos(a.ravel()), r.ravel() * np.sin(a.ravel()), np.full(r.size, -height)])
    y, z = np.meshgrid(np.linspace(-0.9, 0.9, 10), np.linspace(-1.1, -0.2, 5))
    face = np.column_stack([np.full(y.size, -face_range), y.ravel(), z.ravel()])
    return np.vstack([road, face]), face


def test_a_far_car_is_no_ground():
    """Past the fixed windows' reach the road's rings lie metres apart (here 9 m around 75 m): with
    windows as wide as the rings' gap the car stands above the map, with fixed ones it is the ground."""
    pts, face = _road_and_face()
    ringed = estimate_ground(pts, GroundParams(ring_elevations_deg=RINGS, sensor_height=1.7))
    fixed = estimate_ground(pts, GroundParams(ring_elevations_deg=(), sensor_height=1.7))
    assert np.all(ringed.height_above(face) > 0.45)
    assert abs(float(ringed.height_at(face[:1, :2])[0]) + 1.7) < 0.1
    # the old map: the car's lowest points are its road, the map rises under it
    assert float(fixed.height_at(face[:1, :2])[0]) > -1.7 + 0.15
    assert np.min(fixed.height_above(face)) < np.min(ringed.height_above(face)) - 0.25
    measured = estimate_ground(pts)  # the ladder and the height read from the points themselves
    assert np.all(measured.height_above(face) > 0.45) and measured.info["rings"] > 0


@pytest.mark.parametrize("beams", [32, 64, 128])
def test_the_ground_of_a_synthetic_street_under_a_far_car(beams):
    frame = _far_car_frame(beams)
    box = frame.labels.boxes[0]
    g = estimate_ground(frame.points)
    assert abs(float(g.height_at(box[None, :2])[0]) - (box[2] - box[5] / 2)) < 0.15


def test_a_far_car_seen_end_on_is_boxed_along_the_line_of_sight():
    frame = _far_car_frame(64)
    pts, labels = frame.points, frame.labels
    keep, inside = scored_objects(pts, labels.boxes, labels.classes, 5)
    ref = labels.boxes[0]
    res = one_click(build_context(pts, "geometric"), simulated_click(pts, ref, inside[:, 0]))
    assert res.ok, res.reason
    assert abs(np.cos(res.box[6] - ref[6])) > np.cos(np.deg2rad(20))  # along x, not across the road
    assert res.diagnostics.get("end_on") and bev_iou(res.box, ref) > 0.4
    off = one_click(build_context(pts, "geometric"), simulated_click(pts, ref, inside[:, 0]),
                    OneClickParams(end_on_length=False))
    assert not off.diagnostics.get("end_on")


def test_a_side_seen_at_a_slant_is_not_taken_for_an_end_face():
    """A car 30 degrees off the line of sight shows part of its side: no end-on rule."""
    car = {"cls": "Car", "box": [25.0, 0.0, 0, 4.4, 1.8, 1.5, np.deg2rad(35.0)]}
    frame = scene_with_objects([car]).frames[0]
    pts, labels = frame.points, frame.labels
    keep, inside = scored_objects(pts, labels.boxes, labels.classes, 5)
    res = one_click(build_context(pts, "geometric"), simulated_click(pts, labels.boxes[0], inside[:, 0]))
    assert res.ok and not res.diagnostics.get("end_on")
    assert bev_iou(res.box, labels.boxes[0]) > 0.6
