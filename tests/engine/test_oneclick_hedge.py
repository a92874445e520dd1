"""A car parked against a hedge: the hedge's leaves are no flat sheet, it may end within the
cluster, and it stands taller than the car; it is dropped from the cluster and not added back as a
piece."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import enlarge_boxes, points_in_box
from sane.iou import bev_iou
from sane.metrics import simulated_click
from sane.oneclick import OneClickParams, build_context, one_click
from sane.synthetic import scene_with_objects

OFF = dict(sheet_rough_tol=0.0, sheet_tall_above=0.0, sheet_not_piece=False)


def _car_by_a_hedge(x: float = 32.0, gap: float = 0.25, length: float = 4.6, depth: float = 0.3):
    """A car and, just behind it as the sensor sees it, a hedge as long as the car and 2.8 m tall,
    its leaves scattered ``depth`` metres deep (a wall's surface, jittered)."""
    car = [x, -3.0, 0.0, 4.2, 1.7, 1.5, 0.0]
    hedge = [x, -3.0 - 0.85 - gap - 0.1, 0.0, length, 0.2, 2.8, 0.0]
    frame = scene_with_objects([{"cls": "Car", "box": car}, {"cls": "Wall", "box": hedge}]).frames[0]
    pts = frame.points.copy()
    on_hedge = points_in_box(pts[:, :3], enlarge_boxes(np.asarray(hedge)[None], 0.1)[0])
    rng = np.random.default_rng(0)
    pts[on_hedge, 1] -= rng.uniform(0.0, depth, on_hedge.sum())  # leaves behind the hedge's face
    return pts, frame.labels.boxes[0], on_hedge


def _click(points, ref, params):
    ctx = build_context(points, params=params)
    inside = points_in_box(points[:, :3], ref)
    return one_click(ctx, simulated_click(points, ref, inside), params)


def test_a_car_against_a_tall_rough_hedge_loses_the_hedge():
    points, ref, on_hedge = _car_by_a_hedge()
    glued = _click(points, ref, OneClickParams(**OFF))
    res = _click(points, ref, OneClickParams())
    assert glued.ok and res.ok
    assert on_hedge[glued.indices].sum() > 20  # the old rule kept the hedge in the cluster
    assert on_hedge[res.indices].sum() <= 2
    assert res.diagnostics["structure_points"] > 20
    assert res.box[4] <= 1.9 and res.class_name == "Car"
    assert bev_iou(res.box, ref) >= 0.7 and bev_iou(res.box, ref) > bev_iou(glued.box, ref)


@pytest.mark.parametrize("switch", ["sheet_rough_tol", "sheet_tall_above"])
def test_each_rule_is_needed_here(switch):
    # the hedge is rough (the flat tolerance misses it) and ends with the car (it does not run on
    # past the cluster): without either rule it stays
    points, ref, on_hedge = _car_by_a_hedge()
    res = _click(points, ref, OneClickParams(**{switch: 0.0}))
    assert res.ok and on_hedge[res.indices].sum() > 20
