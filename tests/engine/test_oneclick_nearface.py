"""A vehicle's seen near face stays where it was seen: the box grows away from the sensor, never
toward it (round 2 of issue 16: far cars seen from behind grew 1-2 m toward the sensor)."""

from __future__ import annotations

import numpy as np
import pytest

from sane.ground import GroundModel
from sane.iou import bev_iou
from sane.oneclick import OneClickParams, RangeImage, build_context, one_click
from sane.oneclick.fit import fit_cluster
from sane.oneclick.lshape import rectangle_at
from sane.oneclick.params import SIZE_PRIORS
from sane.oneclick.sight import Allowance, floor_to_min, grow_to_prior, near_face
from sane.synthetic import scene_with_objects

GROUND_Z = -1.73
FACE_X = 30.0  # the rear face of the car ahead, seen from behind


def _rear_face(x: float = FACE_X, half_width: float = 0.8, gap=None, step: float = 0.05) -> np.ndarray:
    """A dense vertical sheet across the lane at ``x``: a car's rear seen from the sensor.
    ``gap`` (lo, hi): a stripe of y with no returns (dark paint, a glass pane)."""
    y = np.arange(-half_width, half_width + 1e-9, step)
    if gap is not None:
        y = y[(y < gap[0]) | (y > gap[1])]
    z = np.arange(0.3, 1.3, step) + GROUND_Z
    yy, zz = np.meshgrid(y, z, indexing="ij")
    return np.column_stack([np.full(yy.size, x), yy.ravel(), zz.ravel()])


def _scene_points(face: np.ndarray) -> np.ndarray:
    """The face, the road in front of it, and a wall far behind it that beams through a gap hit."""
    gx, gy = np.meshgrid(np.arange(3.0, FACE_X - 0.5, 0.25), np.arange(-3.0, 3.0, 0.1), indexing="ij")
    road = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, GROUND_Z)])
    wy, wz = np.meshgrid(np.arange(-6.0, 6.0, 0.05), np.arange(GROUND_Z, GROUND_Z + 3.0, 0.05), indexing="ij")
    wall = np.column_stack([np.full(wy.size, 55.0), wy.ravel(), wz.ravel()])
    return np.vstack([face, road, wall])


def test_a_seen_near_face_is_found_only_when_the_low_body_reaches_it():
    face = _rear_face()
    rect = rectangle_at(face[:, :2], 0.0)
    prm = OneClickParams()
    assert near_face(rect, 0, face[:, :2], prm) == -1  # the sensor lies beyond lo along x
    assert near_face(rect, 1, face[:, :2], prm) == 0  # the sensor looks at y from the side
    behind = face.copy()
    behind[:, 0] = -FACE_X  # the same face behind the sensor: its hi side faces it
    assert near_face(rectangle_at(behind[:, :2], 0.0), 0, behind[:, :2], prm) == 1
    # seen over an occluder: the low body never reaches the near edge (only a roof line does)
    roof = np.column_stack([np.linspace(FACE_X, FACE_X + 2.0, 40), np.zeros(40)])
    low = np.column_stack([np.linspace(FACE_X + 1.0, FACE_X + 2.0, 40), np.zeros(40)])
    rect = rectangle_at(np.vstack([roof, low]), 0.0)
    assert near_face(rect, 0, low, prm) == 0


def test_the_floor_grows_away_from_a_near_face():
    prior = SIZE_PRIORS["Car"]
    lo, hi = np.array([30.0, -0.8]), np.array([30.4, 0.8])
    even_lo, even_hi = floor_to_min(lo, hi, 0, prior)
    assert even_lo[0] < 30.0 - 1.0  # no face named: both ways, as before
    away_lo, away_hi = floor_to_min(lo, hi, 0, prior, near=(-1, 0))
    assert away_lo[0] == pytest.approx(30.0) and away_hi[0] == pytest.approx(30.0 + prior.min_length)
    # the same face behind the sensor (x from -30.4 to -30): its hi side is the near face
    back_lo, back_hi = floor_to_min(np.array([-30.4, -0.8]), np.array([-30.0, 0.8]), 0, prior, near=(1, 0))
    assert back_hi[0] == pytest.approx(-30.0) and back_lo[0] == pytest.approx(-30.0 - prior.min_length)


def test_a_blocked_far_side_does_not_push_the_box_toward_the_sensor():
    face = _rear_face()
    rect = rectangle_at(face[:, :2], 0.0)
    prm = OneClickParams()
    flat = GroundModel.flat(GROUND_Z)
    allowance = Allowance(rect, flat, None, 1.3, 5.0, face[:, :2], prm)
    allowance.cache = {}
    # beams through the far side everywhere (a short, fully seen car), the near side open: the
    # box may not take the space in front of the face it was seen by
    blocked = {(0, 1): 0.0, (0, -1): 5.0, (1, 1): 0.0, (1, -1): 0.0}
    allowance.__class__ = type("Stub", (Allowance,), {
        "__call__": lambda self, k, sign, need, floor: min(need, blocked[(k, sign)])})
    lo, hi, grown, _, _ = grow_to_prior(rect, 0, SIZE_PRIORS["Car"], allowance)
    assert lo[0] == pytest.approx(rect.lo[0])  # the near face stays
    assert grown[0] == pytest.approx(0.0)


def test_a_dark_stripe_on_the_rear_face_does_not_put_the_car_in_front_of_it():
    # a gap in the face at one side lets beams through to the wall: the far side's line of sight
    # sees through there, but in the face's shadow one probe alone is no evidence
    face = _rear_face(gap=(0.35, 0.8))
    pts = _scene_points(face)
    vis = RangeImage.build(pts)
    fit = fit_cluster(face, GroundModel.flat(GROUND_Z), OneClickParams(), class_name="Car", visibility=vis)
    box = fit.box
    near_edge = box[0] - box[3] / 2.0 * abs(np.cos(box[6])) - box[4] / 2.0 * abs(np.sin(box[6]))
    assert near_edge >= FACE_X - 0.3  # the box starts at the face ...
    assert box[0] > FACE_X + 1.2  # ... and lies behind it
    assert abs(np.sin(box[6])) < 0.2  # along the line of sight


@pytest.mark.parametrize("yaw", [0.0, np.pi])
def test_a_car_seen_end_on_far_ahead_lies_behind_its_face(yaw):
    ref = np.array([32.0, 0.5, 0.0, 4.2, 1.8, 1.5, yaw])
    scene = scene_with_objects([{"cls": "Car", "box": ref.tolist()}])
    frame = scene.frames[0]
    ctx = build_context(frame.points)
    lab = frame.labels.boxes[0]
    inside = np.abs(frame.points[:, 1] - lab[1]) < lab[4] / 2
    inside &= np.abs(frame.points[:, 0] - lab[0]) < lab[3] / 2
    pts = frame.points[inside]
    click = pts[np.argmax(pts[:, 2])][:3]
    res = one_click(ctx, click)
    assert res.ok, res.reason
    seen_near = float(frame.points[res.indices, 0].min())
    assert res.box[0] - res.box[3] / 2.0 >= seen_near - 0.3
    assert bev_iou(res.box, lab) > 0.6


def _front_gap(box: np.ndarray, pts: np.ndarray) -> float:
    """Metres by which the box reaches nearer the sensor than the nearest of its object's points,
    along the line of sight through the box's centre."""
    sight = box[:2] / np.linalg.norm(box[:2])
    corners = np.array([[sx * box[3] / 2, sy * box[4] / 2] for sx in (-1, 1) for sy in (-1, 1)])
    c, s = np.cos(box[6]), np.sin(box[6])
    xy = corners @ np.array([[c, s], [-s, c]]) + box[:2]
    return float((pts[:, :2] @ sight).min() - (xy @ sight).min())


def test_far_real_vehicles_do_not_grow_toward_the_sensor(data_dir):
    from sane.io import load_dataset
    from sane.metrics import class_group, scored_objects, simulated_click

    gaps = []
    for name in ("object", "object_extra"):
        for scene in load_dataset(data_dir / "kitti" / name):
            for frame in scene.frames:
                ctx = build_context(frame.points)
                keep, inside = scored_objects(frame.points, frame.labels.boxes, frame.labels.classes, 20)
                for m in keep:
                    ref = frame.labels.boxes[m]
                    if class_group(frame.labels.classes[m]) != "vehicle" or np.hypot(*ref[:2]) < 20:
                        continue
                    click = simulated_click(frame.points, ref, inside[:, m])
                    res = one_click(ctx, click) if click is not None else None
                    if res is not None and res.ok:
                        gaps.append(_front_gap(res.box, frame.points[res.indices]))
                frame.drop_points()
    gaps = np.array(gaps)
    assert gaps.size >= 30
    # round 1: boxes of far cars seen from behind reached 1-2.5 m in front of their rear face
    assert np.mean(gaps > 1.0) <= 0.1, np.round(np.sort(gaps)[-8:], 2)
