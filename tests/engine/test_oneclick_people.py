"""One-click on people and what they stand beside: groups, poles, cars in a row, the user's class."""

from __future__ import annotations

import numpy as np
import pytest

from sane.iou import bev_iou
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import OneClickParams, build_context, guess_class, one_click
from sane.oneclick.people import pole_mask, profile_cut, split_people_profile
from sane.synthetic import scene_with_objects


def _clicks(objects, params=None, class_hint=False):
    """(class, reference, result) for each labelled object, clicked as the benchmark clicks."""
    frame = scene_with_objects(objects).frames[0]
    ctx = build_context(frame.points)
    keep, inside = scored_objects(frame.points, frame.labels.boxes, frame.labels.classes, 1)
    out = []
    for m in keep:
        ref = frame.labels.boxes[m]
        cls = frame.labels.classes[m]
        click = simulated_click(frame.points, ref, inside[:, m])
        res = one_click(ctx, click, params, class_name=cls if class_hint else None)
        out.append((cls, ref, res))
    return out


def _ped(x, y, h=1.75):
    return {"cls": "Pedestrian", "box": [x, y, 0, 0.8, 0.6, h, 0.0]}


@pytest.mark.parametrize("group", [
    [_ped(10.0, -3.0), _ped(10.0, -3.55, 1.7)],  # shoulder to shoulder, seen from the front
    [_ped(12.0, 3.0), _ped(12.0, 3.55, 1.65), _ped(12.0, 4.1, 1.8)],  # three in a row
])
def test_people_standing_together_get_a_box_each(group):
    results = _clicks(group)
    assert len(results) == len(group)
    centres = []
    for _cls, ref, res in results:
        assert res.ok and res.class_name == "Pedestrian", res.diagnostics
        assert bev_iou(res.box, ref) >= 0.4
        assert max(res.box[3:5]) < 1.2  # one person, not the group
        centres.append(res.box[:2])
    gaps = np.linalg.norm(np.array(centres)[:, None] - np.array(centres)[None], axis=2)
    assert gaps[np.triu_indices(len(group), 1)].min() > 0.35


def test_a_person_beside_a_pole_loses_the_pole():
    for pole in ({"cls": "Pole", "box": [20.0, -3.4, 0, 0.2, 0.2, 3.5, 0.0]},
                 {"cls": "Pole", "box": [20.0, -3.4, 0, 0.25, 0.25, 4.0, 0.0], "sign_side": 1}):
        [(_, ref, res)] = _clicks([_ped(20.0, -3.0), pole])
        assert res.ok and res.class_name == "Pedestrian"
        assert bev_iou(res.box, ref) >= 0.45
        assert res.diagnostics.get("pole_points", 0) > 0
        assert res.box[5] < 2.1  # the pole set no height
    off = _clicks([_ped(20.0, -3.0), {"cls": "Pole", "box": [20.0, -3.4, 0, 0.2, 0.2, 3.5, 0.0]}],
                  OneClickParams(drop_poles=False))
    assert off[0][2].class_name != "Pedestrian" or off[0][2].box[5] > 2.1


def test_cars_parked_bumper_to_bumper_are_told_apart():
    cars = [{"cls": "Car", "box": [12.0, 4.0, 0, 4.0, 1.8, 1.5, 0.0]},
            {"cls": "Car", "box": [16.3, 4.0, 0, 4.0, 1.8, 1.5, 0.0]}]
    for _cls, ref, res in _clicks(cars):
        assert res.ok and res.class_name in ("Car", "Van")
        assert bev_iou(res.box, ref) >= 0.6
        assert res.box[3] < 6.0  # one car, not both as a truck


def test_a_long_cluster_no_taller_than_a_car_is_cars():
    assert guess_class((8.5, 1.8), 1.5, 3.0) == "Car"  # to be split, not one truck
    assert guess_class((8.5, 2.5), 3.0, 5.0) == "Truck"
    assert guess_class((8.5, 2.5), 2.2, 5.0) == "Truck"  # taller than a car: a low truck or a wall
    assert guess_class((4.0, 1.7), 1.5, 2.0) == "Car"


def test_profile_cut_parts_two_heads_and_nothing_else():
    rng = np.random.default_rng(3)

    def person(y0, top, n=300):
        # a body up to the shoulders, 0.3 m below the top, and a narrower head above them
        y = np.r_[rng.normal(y0, 0.1, n), rng.normal(y0, 0.05, n // 4)]
        h = np.r_[rng.uniform(0.3, top - 0.3, n), rng.uniform(top - 0.25, top, n // 4)]
        return np.column_stack([np.full(y.size, 12.0) + rng.normal(0, 0.08, y.size), y]), h

    a_xy, a_h = person(0.0, 1.78)
    b_xy, b_h = person(0.55, 1.70)
    xy, h = np.vstack([a_xy, b_xy]), np.r_[a_h, b_h]
    keep = profile_cut(xy, h, np.array([12.0, 0.5]))
    assert keep is not None
    assert keep[len(a_h):].mean() > 0.9 and keep[:len(a_h)].mean() < 0.1
    assert split_people_profile(xy, h, np.array([12.0, 0.0]))[:len(a_h)].mean() > 0.9
    # one person: no cut
    assert profile_cut(a_xy, a_h, np.array([12.0, 0.0])) is None
    # a car's roof: a long plateau, no narrow heads; and too wide for one row of people
    x = rng.uniform(10.0, 14.0, 800)
    y = rng.uniform(-0.8, 0.8, 800)
    roof = np.where(np.abs(x - 12.2) < 1.0, 1.45, 0.9) - rng.uniform(0.0, 0.5, 800)
    assert profile_cut(np.column_stack([x, y]), roof, np.array([12.0, 0.0])) is None
    assert profile_cut(np.column_stack([x, y * 0.2]), roof, np.array([12.0, 0.0])) is None
    # a cyclist: one head over a bicycle
    t = rng.uniform(-0.9, 0.9, 500)
    hc = np.where(np.abs(t) < 0.2, 1.7 - 2.0 * np.abs(t), 0.9 - 0.2 * np.abs(t)) - rng.uniform(0, 0.3, 500)
    assert profile_cut(np.column_stack([12.0 + t, rng.normal(0, 0.05, 500)]), hc, np.array([12.0, 0.0])) is None


def test_pole_mask_needs_a_narrow_column_above_any_head():
    rng = np.random.default_rng(4)
    body = np.column_stack([rng.normal(20.0, 0.12, 300), rng.normal(-3.0, 0.12, 300)])
    body_h = rng.uniform(0.3, 1.75, 300)
    pole = np.column_stack([rng.normal(20.0, 0.03, 120), rng.normal(-3.45, 0.03, 120)])
    pole_h = rng.uniform(0.3, 2.45, 120)
    xy = np.vstack([body, pole])
    h = np.r_[body_h, pole_h]
    xyz = np.column_stack([xy, h - 1.7])
    keep = pole_mask(xyz, h)
    assert keep is not None and keep[:300].mean() > 0.9 and keep[300:].mean() < 0.05
    assert pole_mask(np.column_stack([body, body_h - 1.7]), body_h) is None  # a person alone
    # something wide above head height (a van's roof, a shelter) is no pole
    wide = np.column_stack([rng.uniform(19.0, 21.0, 400), rng.uniform(-4.0, -2.0, 400)])
    wide_h = rng.uniform(0.3, 2.4, 400)
    assert pole_mask(np.column_stack([wide, wide_h - 1.7]), wide_h) is None


def test_the_users_class_is_kept_and_sizes_the_box():
    pair = [_ped(10.0, -3.0), _ped(10.0, -3.55, 1.7)]
    for _cls, ref, res in _clicks(pair, class_hint=True):
        assert res.ok and res.class_name == "Pedestrian"
        assert res.diagnostics["class_source"] == "user"
        assert bev_iou(res.box, ref) >= 0.4
    # a class the engine has no size for is no hint; old calls (no class) still work
    frame = scene_with_objects([{"cls": "Car", "box": [12.0, 4.0, 0, 4.0, 1.8, 1.5, 0.3]}]).frames[0]
    ctx = build_context(frame.points)
    click = simulated_click(frame.points, frame.labels.boxes[0])
    plain = one_click(ctx, click)
    positional = one_click(ctx, click, OneClickParams())
    misc = one_click(ctx, click, None, class_name="Misc")
    told = one_click(ctx, click, class_name="Car")
    for res in (plain, positional, misc, told):
        assert res.ok and bev_iou(res.box, frame.labels.boxes[0]) >= 0.7
    assert np.allclose(plain.box, misc.box) and np.allclose(plain.box, positional.box)
    assert told.class_name == "Car" and told.diagnostics["class_source"] == "user"
    sitting = one_click(ctx, click, class_name="Person_sitting")  # sized as a pedestrian
    assert sitting.ok and sitting.class_name == "Pedestrian"


def test_a_handful_of_far_points_is_not_split_into_people():
    # a sparse far fragment (a dark car's few returns at 40 m) can show two "heads" of a few
    # points each; parting them would leave too few points for any box
    gx, gy = np.meshgrid(np.arange(2.0, 50.0, 0.5), np.arange(-6.0, 6.0, 0.5), indexing="ij")
    road = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -1.73), np.zeros(gx.size)])
    blob = np.array([[0.0, 0.0, 0.0], [0.13, 0.0, 0.13], [0.0, 0.13, 0.26], [0.13, 0.13, 0.0]])
    frag = np.vstack([blob + [40.0, 0.0, -0.73], blob + [40.0, 0.55, -0.73]])
    points = np.vstack([road, np.column_stack([frag, np.zeros(len(frag))])]).astype(np.float32)
    ctx = build_context(points)
    res = one_click(ctx, frag[0])
    assert res.ok, res.reason
    assert res.indices.size == len(frag)
    assert not res.diagnostics["people_split"]
