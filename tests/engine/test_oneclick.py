"""One-click annotation on ray-cast synthetic frames (exact reference boxes) and hand-made points."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.errors import InputError
from sane.ground import GroundModel
from sane.iou import bev_iou
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import (
    NO_OBJECT,
    OneClickParams,
    build_context,
    estimate_height,
    fit_box_to_points,
    fit_rectangle,
    one_click,
)
from sane.synthetic import scene_with_objects


def _frame(objects):
    return scene_with_objects(objects).frames[0]


def _click_all(frame, params=None):
    """(reference box, result) for every labelled object, clicked as the benchmark clicks."""
    ctx = build_context(frame.points, params=params)
    keep, inside = scored_objects(frame.points, frame.labels.boxes, frame.labels.classes, 1)
    out = []
    for m in keep:
        ref = frame.labels.boxes[m]
        out.append((ref, one_click(ctx, simulated_click(frame.points, ref, inside[:, m]), params)))
    return ctx, out


@pytest.fixture(scope="module")
def lone_car():
    return _frame([{"cls": "Car", "box": [10, 0, 0, 4.2, 1.8, 1.5, 0.3]}])


@pytest.fixture(scope="module")
def lone_car_context(lone_car):
    return build_context(lone_car.points)


@pytest.mark.parametrize("box", [[10, 0, 0, 4.2, 1.8, 1.5, 0.3], [15, -5, 0, 4.0, 1.7, 1.5, 0.8],
                                 [25, 6, 0, 4.4, 1.8, 1.5, -0.4]])
def test_click_on_an_isolated_car(box):
    frame = _frame([{"cls": "Car", "box": box}])
    _, [(ref, res)] = _click_all(frame)
    assert res.ok and res.reason == ""
    assert bev_iou(res.box, ref) >= 0.9
    assert res.class_name == "Car"
    assert res.box.dtype == np.float64 and res.box.shape == (7,)
    assert -np.pi <= res.box[6] < np.pi
    # the cluster indexes the frame's points and lies on the car
    from sane.boxes import enlarge_boxes, points_in_box

    inside = points_in_box(frame.points[res.indices, :3], enlarge_boxes(ref[None], 0.2)[0])
    assert res.indices.size > 50 and inside.mean() > 0.98
    # height from the road to the roof, not from the lowest point seen
    assert res.box[2] - res.box[5] / 2 == pytest.approx(ref[2] - ref[5] / 2, abs=0.1)


def test_end_on_car_is_extended_away_from_the_sensor():
    frame = _frame([{"cls": "Car", "box": [15, 0, 0, 4.2, 1.8, 1.5, 0.0]}])
    _, [(ref, res)] = _click_all(frame)
    assert res.ok and bev_iou(res.box, ref) >= 0.75
    # the seen rear face stays put: the box grew forward, not toward the sensor
    assert res.box[0] - res.box[3] / 2 == pytest.approx(ref[0] - ref[3] / 2, abs=0.2)
    _, [(_, bare)] = _click_all(frame, OneClickParams(use_size_priors=False))
    assert bare.ok and bev_iou(bare.box, ref) < 0.3  # only the rear face was seen


@pytest.mark.parametrize("box", [[12, 4, 0, 3.3, 1.6, 1.5, 0.6], [18, 0, 0, 3.3, 1.6, 1.5, 0.7]])
def test_short_fully_seen_car_is_not_stretched_to_the_prior(box):
    frame = _frame([{"cls": "Car", "box": box}])
    _, [(ref, res)] = _click_all(frame)
    assert res.ok and res.box[3] == pytest.approx(3.3, abs=0.15)  # not the 3.9 m prior
    assert bev_iou(res.box, ref) >= 0.9


class _LabellingSegmenter:
    """The geometric segmenter, with every foreground point labelled as one class."""

    name, version = "labelling", "test"

    def __init__(self, class_id):
        from sane.segmentation.geometric import GeometricSegmenter

        self.inner, self.class_id = GeometricSegmenter(), class_id

    def segment(self, points):
        res = self.inner.segment(points)
        res.class_ids[res.class_ids != 0] = self.class_id
        return res


def test_classes_from_a_labelling_segmenter():
    from sane.scene import VEHICLE_CLASSES
    from sane.segmentation.base import PEDESTRIAN, VEHICLE

    frame = _frame([{"cls": "Van", "box": [14, -3, 0, 5.0, 1.9, 2.2, 0.4]}])
    ref = frame.labels.boxes[0]
    keep, inside = scored_objects(frame.points, frame.labels.boxes, frame.labels.classes, 1)
    click = simulated_click(frame.points, ref, inside[:, 0])
    ctx = build_context(frame.points, segmenter=_LabellingSegmenter(VEHICLE))
    res = one_click(ctx, click)
    assert res.ok and res.class_name in VEHICLE_CLASSES
    assert res.diagnostics["class_source"] == "segmenter" and ctx.segmenter == "labelling"
    assert bev_iou(res.box, ref) >= 0.8
    # a segmenter that calls it a pedestrian is believed: a person-sized box
    ped = one_click(build_context(frame.points, segmenter=_LabellingSegmenter(PEDESTRIAN)), click)
    assert ped.ok and ped.class_name == "Pedestrian"
    # a precomputed segmentation (a Celery job's) is used as given
    seg = _LabellingSegmenter(VEHICLE).segment(frame.points)
    again = one_click(build_context(frame.points, segmentation=seg), click)
    assert again.ok and np.allclose(again.box, res.box)


def test_click_on_the_ground_is_no_object(lone_car_context):
    res = one_click(lone_car_context, [6.0, -4.0, -1.73])
    assert not res.ok and res.reason.startswith(NO_OBJECT) and "ground" in res.reason
    assert res.box is None and res.indices.size == 0


def test_click_in_empty_air_is_no_object(lone_car_context):
    res = one_click(lone_car_context, [10.0, 8.0, 0.5])
    assert not res.ok and res.reason.startswith(NO_OBJECT)


@pytest.mark.parametrize("click", [[np.nan, 0, 0], [0, np.inf, 0], [1.0, 2.0], "here", None, [],
                                   [[1, 2, 3], [4, 5, 6, 7]]])
def test_malformed_clicks_are_refused_without_an_exception(lone_car_context, click):
    res = one_click(lone_car_context, click)
    assert not res.ok and res.box is None and res.reason


@pytest.mark.parametrize("click", [[1e4, 0, 0], [10, 0, 500], [-300, -300, -1.7]])
def test_clicks_outside_the_frame(lone_car_context, click):
    res = one_click(lone_car_context, click)
    assert not res.ok and "outside the frame" in res.reason


def test_two_parked_cars_half_a_metre_apart_give_two_boxes():
    frame = _frame([{"cls": "Car", "box": [12, 3, 0, 4.0, 1.8, 1.5, 0]},
                    {"cls": "Car", "box": [16.5, 3, 0, 4.0, 1.8, 1.5, 0]}])
    _, results = _click_all(frame)
    assert len(results) == 2
    (ref_a, a), (ref_b, b) = results
    assert a.ok and b.ok
    assert bev_iou(a.box, ref_a) >= 0.7 and bev_iou(b.box, ref_b) >= 0.7
    assert bev_iou(a.box, b.box) < 0.05
    assert len(np.intersect1d(a.indices, b.indices)) == 0


def test_car_beside_a_wall_is_not_merged_with_it():
    frame = _frame([{"cls": "Car", "box": [14, 4, 0, 4.0, 1.8, 1.5, 0]},
                    {"cls": "Wall", "box": [14, 5.6, 0, 12, 0.3, 3, 0]}])
    _, [(ref, res)] = _click_all(frame)
    assert res.ok and bev_iou(res.box, ref) >= 0.8


def test_pedestrians_side_by_side_get_their_own_boxes():
    frame = _frame([{"cls": "Pedestrian", "box": [8, 3, 0, 0.7, 0.6, 1.75, 0.0]},
                    {"cls": "Pedestrian", "box": [8, 3.8, 0, 0.7, 0.6, 1.75, 0.0]}])
    _, results = _click_all(frame)
    boxes = [r.box for _, r in results if r.ok]
    assert len(boxes) == 2
    assert all(r.class_name == "Pedestrian" for _, r in results)
    assert np.hypot(*(boxes[0][:2] - boxes[1][:2])) > 0.5
    for ref, res in results:
        assert bev_iou(res.box, ref) > 0.4


def test_dbscan_mode(lone_car):
    _, [(ref, res)] = _click_all(lone_car, OneClickParams(mode="dbscan"))
    assert res.ok and bev_iou(res.box, ref) >= 0.85 and res.diagnostics["mode"] == "dbscan"


def test_frame_without_foreground():
    rng = np.random.default_rng(0)
    ground = np.column_stack([rng.uniform(2, 30, 4000), rng.uniform(-10, 10, 4000),
                              np.full(4000, -1.73)]).astype(np.float32)
    ctx = build_context(ground)
    res = one_click(ctx, [10.0, 0.0, -1.7])
    assert not res.ok and res.reason.startswith(NO_OBJECT)


def test_result_is_json_ready(lone_car):
    _, [(_, res)] = _click_all(lone_car)
    data = json.loads(json.dumps(res.to_dict()))
    assert data["ok"] and len(data["box"]) == 7 and data["class_name"] == "Car"
    assert data["diagnostics"]["cluster_points"] == len(data["indices"]) or data["indices"]


def test_context_refuses_bad_points():
    with pytest.raises(InputError):
        build_context(np.zeros((10, 2), dtype=np.float32))


def test_params_are_validated():
    with pytest.raises(InputError):
        OneClickParams(mode="kmeans")
    with pytest.raises(InputError):
        OneClickParams(criterion="closeness+magic")
    with pytest.raises(InputError):
        OneClickParams(radius=0)
    with pytest.raises(InputError):
        OneClickParams.from_dict({"radius": 0.5, "raduis": 0.4})
    p = OneClickParams.from_dict({"radius": 0.5})
    assert p.radius == 0.5 and OneClickParams.from_dict(p.to_dict()) == p


# --- the fitting pieces on hand-made points -----------------------------------------------------


def _l_points(theta, length=4.0, width=1.8, n=200, noise=0.01, seed=0):
    """Two sides of a rectangle (an L, what a scanner sees of a car) at heading ``theta``."""
    rng = np.random.default_rng(seed)
    a = np.column_stack([rng.uniform(0, length, n), np.zeros(n)])
    b = np.column_stack([np.zeros(n // 2), rng.uniform(0, width, n // 2)])
    local = np.vstack([a, b]) + rng.normal(0, noise, (n + n // 2, 2))
    c, s = np.cos(theta), np.sin(theta)
    return local @ np.array([[c, s], [-s, c]]) + [20.0, 5.0]


@pytest.mark.parametrize("criterion", ["closeness", "variance", "closeness+area"])
@pytest.mark.parametrize("theta_deg", [0.0, 17.0, 30.0, 62.5, 89.0])
def test_l_shape_recovers_the_heading(criterion, theta_deg):
    rect = fit_rectangle(_l_points(np.deg2rad(theta_deg)), criterion, 1.0)
    err = (np.rad2deg(rect.theta) - theta_deg + 45.0) % 90.0 - 45.0
    assert abs(err) < 1.0
    assert sorted(rect.extent) == pytest.approx([1.8, 4.0], abs=0.08)


def test_fit_rectangle_degenerate_inputs():
    one = fit_rectangle(np.array([[1.0, 2.0]]))
    assert np.allclose(one.extent, 0) and np.allclose(one.centre, [1.0, 2.0])
    line = fit_rectangle(np.column_stack([np.linspace(0, 3, 30), np.zeros(30)]))
    assert max(line.extent) == pytest.approx(3.0, abs=1e-4)


def _l_points_3d(theta, centre_xy, ground_z=-1.7, top=0.0):
    xy = _l_points(theta, n=300) - [20.0, 5.0] + centre_xy
    rng = np.random.default_rng(1)
    z = rng.uniform(ground_z + 0.3, top, xy.shape[0])
    return np.column_stack([xy, z])


def test_fit_box_to_points_uses_the_hint_heading_and_size():
    theta = np.deg2rad(25.0)
    pts = _l_points_3d(theta, [20.0, 5.0])
    box = fit_box_to_points(pts, ground=-1.7)  # no hint: the points are the object
    assert sorted(box[3:5]) == pytest.approx([1.8, 4.0], abs=0.1)
    assert (np.rad2deg(box[6]) - 25.0 + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=1.5)
    assert box[2] - box[5] / 2 == pytest.approx(-1.7, abs=1e-6)
    assert box[2] + box[5] / 2 == pytest.approx(pts[:, 2].max(), abs=1e-6)
    # a hint bigger than what was seen: its size wins on the sides the scanner did not see
    hint = np.r_[box[:3], 4.6, 2.0, 1.6, box[6]]
    refit = fit_box_to_points(pts, hint, ground=-1.7)
    assert refit[3] == pytest.approx(4.6, abs=0.05) and refit[4] == pytest.approx(2.0, abs=0.05)
    assert (np.rad2deg(refit[6] - hint[6]) + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=1.5)
    # a hint the user turned by 90 degrees: its heading says which side is the length
    turned = np.r_[box[:3], 6.0, 6.0, 1.6, box[6] + np.pi / 2]
    refit = fit_box_to_points(pts, turned, ground=-1.7, params=OneClickParams(use_size_priors=False))
    assert (np.rad2deg(refit[6] - turned[6]) + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=1.5)
    assert refit[3] == pytest.approx(1.8, abs=0.1) and refit[4] == pytest.approx(4.0, abs=0.1)
    with pytest.raises(InputError):
        fit_box_to_points(np.zeros((2, 3)))
    lonely = np.array([10.0, 0, -1, 4, 2, 1.5, 0])
    assert np.allclose(fit_box_to_points(np.zeros((0, 3)), lonely), lonely)


def test_estimate_height_from_ground_and_top():
    rng = np.random.default_rng(2)
    box = np.array([10.0, 2.0, -0.5, 4.0, 1.8, 1.0, 0.4])
    body = np.column_stack([rng.uniform(-1.8, 1.8, 500), rng.uniform(-0.8, 0.8, 500),
                            rng.uniform(-1.4, -0.2, 500)])
    c, s = np.cos(0.4), np.sin(0.4)
    body[:, :2] = body[:, :2] @ np.array([[c, s], [-s, c]]) + box[:2]
    road = np.column_stack([rng.uniform(4, 16, 3000), rng.uniform(-4, 8, 3000),
                            -1.72 + rng.normal(0, 0.01, 3000)])
    pts = np.vstack([body, road])
    for ground in (GroundModel.flat(-1.72), -1.72, np.array([0, 0, 1.0, 1.72]), None):
        out = estimate_height(pts, box, ground)
        assert out[2] - out[5] / 2 == pytest.approx(-1.72, abs=0.03)
        assert out[2] + out[5] / 2 == pytest.approx(body[:, 2].max(), abs=1e-6)
        assert np.allclose(out[[0, 1, 3, 4, 6]], box[[0, 1, 3, 4, 6]])
    with pytest.raises(InputError):
        estimate_height(pts, box, ground="road")
    with pytest.raises(InputError):
        estimate_height(pts, box[:5])


# --- outline heading and mirror-free footprint ---------------------------------------------------


def _car_shell(yaw_deg=0.0, centre=(12.0, 4.0), size=(4.2, 1.8, 1.5), mirrors=True, slant_deg=12.0):
    """Points of a car seen from the sensor at the origin: its near side and rear panels (low
    band), a roof crossed by scan lines at a slant, and two side mirrors sticking out 0.22 m."""
    rng = np.random.default_rng(3)
    L, W, H = size
    parts = []
    # near long side (y = -W/2 in the car frame faces the sensor) and rear (x = -L/2)
    x = rng.uniform(-L / 2, L / 2, 300)
    parts.append(np.c_[x, np.full(300, -W / 2), rng.uniform(0.35, 0.8, 300)])
    y = rng.uniform(-W / 2, W / 2, 120)
    parts.append(np.c_[np.full(120, -L / 2), y, rng.uniform(0.35, 0.8, 120)])
    # roof: short scan lines across the roof at a slant to the car's axes
    t = np.deg2rad(slant_deg)
    for k in range(8):
        u = np.linspace(-0.7, 0.7, 30)
        rx = -1.0 + 0.28 * k + u * np.sin(t)
        ry = u * np.cos(t)
        parts.append(np.c_[rx, ry, np.full(30, H)])
    if mirrors:
        for side in (-1, 1):
            parts.append(np.c_[rng.uniform(0.8, 1.0, 15), np.full(15, side * (W / 2 + 0.22)),
                               rng.uniform(0.95, 1.05, 15)])
    p = np.vstack(parts)
    a = np.deg2rad(yaw_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    xy = p[:, :2] @ rot.T + np.asarray(centre)
    return np.c_[xy, p[:, 2]]


def test_outline_is_the_near_panels_not_the_roof():
    from sane.oneclick.fit import outline_mask

    pts = _car_shell(mirrors=False)
    ground = GroundModel.flat(0.0)
    mask = outline_mask(pts, ground)
    assert mask is not None and 15 <= mask.sum() < pts.shape[0] / 2
    assert np.all(pts[mask, 2] <= 0.9)  # no roof point
    assert outline_mask(pts[:2], ground) is None


@pytest.mark.parametrize("yaw_deg", [0.0, 17.0, -35.0])
def test_heading_of_a_near_car_ignores_slanted_roof_lines(yaw_deg):
    from sane.oneclick.fit import fit_cluster

    pts = _car_shell(yaw_deg=yaw_deg, mirrors=False)
    fit = fit_cluster(pts, GroundModel.flat(0.0), OneClickParams(), class_name="Car")
    err = np.rad2deg(abs(np.mod(fit.box[6] - np.deg2rad(yaw_deg) + np.pi / 4, np.pi / 2) - np.pi / 4))
    assert err < 2.0


def test_vehicle_footprint_leaves_the_mirrors_out():
    from sane.oneclick.fit import body_bounds, fit_cluster

    ground = GroundModel.flat(0.0)
    pts = _car_shell(mirrors=True)
    fit = fit_cluster(pts, ground, OneClickParams(), class_name="Car")
    assert abs(fit.box[4] - 1.8) < 0.1  # the mirrors would make it 2.24
    assert abs(np.rad2deg(fit.box[6])) < 2.0
    # a band with too little of the body keeps the bounds of every point
    few = np.vstack([pts[pts[:, 2] > 0.9], pts[pts[:, 2] <= 0.9][:5]])
    rect = body_bounds(few, ground, 0.0, 0.0, 1.5)
    assert rect.extent[1] > 2.1


@pytest.mark.parametrize("x, gap, wall_height", [(30.0, 0.3, 2.2), (35.0, 0.4, 1.8)])
def test_car_glued_to_a_fence_behind_it_loses_the_fence(x, gap, wall_height):
    # a long thin wall just behind a far car: the growing glues them; the wall is no face of the
    # car (the car lies between it and the sensor) and runs on past the cluster
    car = [x, -3.0, 0, 4.2, 1.7, 1.5, 0.0]
    frame = _frame([{"cls": "Car", "box": car},
                    {"cls": "Wall", "box": [x, -3.0 - 0.85 - gap - 0.1, 0, 20.0, 0.2, wall_height, 0]}])
    keep = OneClickParams(drop_structures=False)
    _, [(ref, glued)] = _click_all(frame, keep)
    _, [(_, res)] = _click_all(frame)
    assert res.ok and bev_iou(res.box, ref) >= 0.75
    assert bev_iou(res.box, ref) > bev_iou(glued.box, ref) + 0.1
    assert res.box[4] <= 1.9  # the width is the car's, not car + gap + wall


def test_a_cars_own_faces_are_never_a_far_sheet(lone_car_context, lone_car):
    from sane.oneclick.structure import drop_far_sheet, far_sheet

    ctx = lone_car_context
    ref = lone_car.labels.boxes[0]
    inside = np.flatnonzero(np.all(np.abs(ctx.fg_xyz[:, :2] - ref[:2]) <= 2.5, axis=1))
    xyz = ctx.fg_xyz[inside]
    assert far_sheet(xyz, ctx.ground.height_above(xyz)) is None
    assert np.array_equal(drop_far_sheet(ctx, inside)[0], inside)
