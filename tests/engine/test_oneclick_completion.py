"""A vehicle that falls apart into pieces (a dark or sparse car, a gap wider than the growing
radius) is grown again at a wider radius, and kept whole only while it is still one vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from sane.boxes import enlarge_boxes, points_in_box, to_box_frame
from sane.iou import bev_iou
from sane.metrics import simulated_click
from sane.oneclick import OneClickParams, build_context, one_click
from sane.synthetic import scene_with_objects

CAR = [25.0, 3.0, 0.0, 4.2, 1.8, 1.5, 0.5]  # seen from its rear quarter: both its rear and its side


def _car_with_a_gap(gap_from: float, gap_to: float, extra=()):
    """The ray-cast car with its points between ``gap_from`` and ``gap_to`` (metres along its
    length, from its centre) taken out, as a dark band of the body returns nothing."""
    frame = scene_with_objects([{"cls": "Car", "box": CAR}, *extra]).frames[0]
    ref = frame.labels.boxes[0]
    pts = frame.points
    on_car = points_in_box(pts[:, :3], enlarge_boxes(ref[None], 0.2)[0])  # its surface too
    along = to_box_frame(pts[:, :3], ref)[:, 0]
    keep = ~(on_car & (along > gap_from) & (along < gap_to))
    return pts[keep], ref


def _click(points, ref, params=None):
    ctx = build_context(points, params=params)
    inside = points_in_box(points[:, :3], ref)
    return ctx, one_click(ctx, simulated_click(points, ref, inside), params), inside


def test_a_car_split_by_a_dark_band_is_clicked_whole():
    points, ref = _car_with_a_gap(-1.3, -0.4)  # 0.9 m: wider than the 0.5 m radius at 25 m
    ctx, res, inside = _click(points, ref)
    _, alone, _ = _click(points, ref, OneClickParams(complete_factor=1.0))
    car_fg = np.intersect1d(np.flatnonzero(inside), ctx.fg_index)
    assert alone.ok and res.ok
    # without the second growth only the clicked piece is found; with it, the whole car
    assert np.intersect1d(alone.indices, car_fg).size < 0.8 * car_fg.size
    assert np.intersect1d(res.indices, car_fg).size >= 0.9 * car_fg.size
    assert res.diagnostics["completed_voxels"] > 0 and "completed_voxels" not in alone.diagnostics
    assert bev_iou(res.box, ref) >= 0.8
    assert bev_iou(res.box, ref) > bev_iou(alone.box, ref)


def test_a_whole_car_is_not_grown_again():
    points, ref = _car_with_a_gap(0.0, 0.0)  # nothing taken out
    _, res, _ = _click(points, ref)
    assert res.ok and "completed_voxels" not in res.diagnostics
    assert bev_iou(res.box, ref) >= 0.85


def test_the_wider_growth_never_glues_a_piece_to_the_next_car():
    # a second car parked 0.8 m ahead: the wider radius reaches it too, and the two together are
    # longer than any car, so the clicked piece is not grown into them
    ahead = np.array([np.cos(CAR[6]), np.sin(CAR[6])]) * (CAR[3] + 0.8)
    other = {"cls": "Car", "box": [CAR[0] + ahead[0], CAR[1] + ahead[1], 0.0, *CAR[3:]]}
    points, ref = _car_with_a_gap(-1.3, -0.4, extra=[other])
    _, res, _ = _click(points, ref)
    assert res.ok and "completed_voxels" not in res.diagnostics
    assert res.box[3] <= 5.6
    on_other = points_in_box(points[res.indices, :3], np.asarray(other["box"], dtype=np.float64))
    assert not on_other.any()
    # without the other car the same piece is completed (so the refusal is the other car's doing)
    _, alone, _ = _click(*_car_with_a_gap(-1.3, -0.4))
    assert alone.diagnostics.get("completed_voxels", 0) > 0


@pytest.mark.parametrize("factor", [1.0, 0.5])
def test_a_factor_of_one_or_less_turns_the_second_growth_off(factor):
    points, ref = _car_with_a_gap(-1.3, -0.4)
    _, res, _ = _click(points, ref, OneClickParams(complete_factor=factor))
    assert res.ok and "completed_voxels" not in res.diagnostics
