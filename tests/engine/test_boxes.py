"""Box geometry (sane/boxes.py): yaw wrapping, corners, point membership, transforms, KITTI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sane.boxes import (
    as_boxes,
    bev_corners,
    corners_3d,
    enlarge_boxes,
    kitti_camera_to_lidar,
    lidar_to_kitti_camera,
    points_in_box,
    points_in_boxes,
    rotation_z,
    to_box_frame,
    transform_boxes,
    wrap_yaw,
)
from sane.errors import InputError

PI = math.pi


def rect_from_velo(calib_file: Path) -> np.ndarray:
    """Tiny KITTI calib parser for these tests: R0_rect (padded) @ Tr_velo_to_cam (padded)."""
    values = {}
    for line in calib_file.read_text().splitlines():
        if ":" in line:
            key, rest = line.split(":", 1)
            values[key.strip()] = np.array(rest.split(), dtype=np.float64)
    r0 = np.eye(4)
    r0[:3, :3] = values["R0_rect"].reshape(3, 3)
    tr = np.eye(4)
    tr[:3, :4] = values["Tr_velo_to_cam"].reshape(3, 4)
    return r0 @ tr


def read_label_objects(label_file: Path):
    """(type, h, w, l, x, y, z, ry) of every non-DontCare line of a KITTI label_2 file."""
    out = []
    for line in label_file.read_text().splitlines():
        f = line.split()
        if f and f[0] != "DontCare":
            out.append((f[0], *map(float, f[8:15])))
    return out


# --- wrap_yaw ---------------------------------------------------------------------------------


def test_wrap_yaw_hand_values():
    assert wrap_yaw(0.0) == 0.0
    assert wrap_yaw(PI) == pytest.approx(-PI)
    assert wrap_yaw(-PI) == pytest.approx(-PI)
    assert wrap_yaw(3 * PI / 2) == pytest.approx(-PI / 2)
    assert wrap_yaw(-3 * PI / 2) == pytest.approx(PI / 2)
    assert wrap_yaw(7 * PI + 0.25) == pytest.approx(-PI + 0.25)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_yaw_range_and_congruence(yaw):
    w = float(wrap_yaw(yaw))
    assert -PI <= w < PI
    assert math.cos(w) == pytest.approx(math.cos(yaw), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(yaw), abs=1e-9)


def test_wrap_yaw_vectorised():
    w = wrap_yaw(np.linspace(-20, 20, 1001))
    assert w.shape == (1001,)
    assert np.all((w >= -PI) & (w < PI))


# --- as_boxes ---------------------------------------------------------------------------------


def test_as_boxes_shapes_copy_and_wrap():
    one = as_boxes([1, 2, 3, 4, 2, 1.5, 3 * PI / 2])
    assert one.shape == (1, 7) and one.dtype == np.float64
    assert one[0, 6] == pytest.approx(-PI / 2)
    assert as_boxes([]).shape == (0, 7)
    src = np.zeros((3, 7))
    out = as_boxes(src)
    out[0, 0] = 5.0
    assert src[0, 0] == 0.0  # a copy, not a view
    assert as_boxes(np.zeros((4, 7), dtype=np.float32)).dtype == np.float64


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((3, 6)),
        np.zeros((2, 7, 1)),
        np.zeros(6),
        np.zeros((7, 2)),
        [[0, 0, 0, 1, 1, np.nan, 0]],
        [[0, 0, np.inf, 1, 1, 1, 0]],
        [[0, 0, 0, -1, 1, 1, 0]],
        [[0, 0, 0, 1, 1, -0.1, 0]],
    ],
)
def test_as_boxes_rejects_bad_input(bad):
    with pytest.raises(InputError):
        as_boxes(bad, name="my boxes")


def test_as_boxes_error_names_the_input():
    with pytest.raises(InputError, match="my boxes"):
        as_boxes(np.zeros((2, 5)), name="my boxes")


# --- corners ---------------------------------------------------------------------------------


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_bev_corners_hand_box():
    c = bev_corners(np.array([1.0, 2.0, 0.0, 4.0, 2.0, 1.0, 0.0]))
    # front-right, front-left, rear-left, rear-right
    assert np.allclose(c[0], [[3, 1], [3, 3], [-1, 3], [-1, 1]])
    c = bev_corners(np.array([0.0, 0.0, 0.0, 4.0, 2.0, 1.0, PI / 2]))
    assert np.allclose(c[0], [[1, 2], [-1, 2], [-1, -2], [1, -2]], atol=1e-12)


def test_bev_corners_counter_clockwise_and_area():
    rng = np.random.default_rng(0)
    boxes = np.column_stack(
        [rng.normal(size=(50, 3)) * 10, rng.uniform(0.1, 8, (50, 3)), rng.uniform(-PI, PI, 50)]
    )
    c = bev_corners(boxes)
    assert c.shape == (50, 4, 2)
    for k in range(50):
        assert _signed_area(c[k]) == pytest.approx(boxes[k, 3] * boxes[k, 4], rel=1e-12)
        assert np.allclose(c[k].mean(axis=0), boxes[k, :2])
        # the first edge (front-right -> front-left) is the front face: it points along +90 deg
        edge = c[k, 1] - c[k, 0]
        heading = np.array([math.cos(boxes[k, 6]), math.sin(boxes[k, 6])])
        assert np.dot(edge, heading) == pytest.approx(0.0, abs=1e-9)
        assert heading[0] * edge[1] - heading[1] * edge[0] == pytest.approx(boxes[k, 4], rel=1e-9)


def test_corners_3d():
    b = np.array([1.0, 2.0, 3.0, 4.0, 2.0, 1.0, 0.4])
    c = corners_3d(b)
    assert c.shape == (1, 8, 3)
    assert np.allclose(c[0, :4, :2], bev_corners(b)[0])
    assert np.allclose(c[0, 4:, :2], bev_corners(b)[0])
    assert np.allclose(c[0, :4, 2], 2.5)
    assert np.allclose(c[0, 4:, 2], 3.5)
    assert np.allclose(c[0].mean(axis=0), b[:3])
    assert corners_3d(np.zeros((0, 7))).shape == (0, 8, 3)


# --- point membership ------------------------------------------------------------------------


def test_to_box_frame():
    b = np.array([1.0, 1.0, 0.0, 4.0, 2.0, 1.0, PI / 2])
    local = to_box_frame(np.array([[1.0, 3.0, 0.5]]), b)  # 2 m ahead along the heading (+y)
    assert np.allclose(local, [[2.0, 0.0, 0.5]], atol=1e-12)


def test_points_in_box_inside_outside_boundary():
    b = np.array([0.0, 0.0, 0.0, 4.0, 2.0, 2.0, 0.0])
    pts = np.array(
        [
            [0.0, 0.0, 0.0],  # centre
            [1.9, 0.9, 0.9],  # inside near a corner
            [2.0, 1.0, 1.0],  # exactly on a corner: bounds are inclusive
            [2.0, 0.0, 0.0],  # on the front face
            [0.0, 0.0, -1.0],  # on the bottom face
            [2.01, 0.0, 0.0],  # just outside the front
            [0.0, 1.2, 0.0],  # outside the side
            [0.0, 0.0, 1.5],  # above
        ]
    )
    assert points_in_box(pts, b).tolist() == [True, True, True, True, True, False, False, False]
    # margin grows every side
    assert points_in_box(pts, b, margin=0.25).tolist() == [True] * 7 + [False]
    assert points_in_box(pts, b, margin=0.5).all()


def test_points_in_box_rotated():
    b = np.array([10.0, -5.0, 1.0, 4.0, 1.0, 2.0, PI / 4])
    c, s = math.cos(PI / 4), math.sin(PI / 4)
    along = np.array([c, s])
    across = np.array([-s, c])
    centre = b[:2]
    pts = np.array(
        [
            [*(centre + 1.9 * along), 1.0],  # inside near the front
            [*(centre - 1.9 * along + 0.4 * across), 1.5],  # inside near rear-left
            [*(centre + 0.6 * across), 1.0],  # beyond the side
            [*(centre + 2.1 * along), 1.0],  # beyond the front
            [*(centre + 1.9 * np.array([1.0, 0.0])), 1.0],  # inside the axis-aligned hull only
        ]
    )
    assert points_in_box(pts, b).tolist() == [True, True, False, False, False]
    # float32 (N, 4) points as the shared layout has them
    pts4 = np.column_stack([pts, np.zeros(len(pts))]).astype(np.float32)
    assert points_in_box(pts4, b).tolist() == [True, True, False, False, False]


def test_points_in_boxes_matches_per_box():
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-10, 10, (3000, 2)), rng.uniform(-2, 2, 3000)])
    boxes = np.column_stack(
        [rng.uniform(-8, 8, (6, 2)), rng.uniform(-1, 1, 6), rng.uniform(0.5, 6, (6, 3)),
         rng.uniform(-PI, PI, 6)]
    )
    for margin in (0.0, 0.3):
        mask = points_in_boxes(pts, boxes, margin=margin)
        assert mask.shape == (3000, 6)
        for m in range(6):
            assert np.array_equal(mask[:, m], points_in_box(pts, boxes[m], margin=margin))
    assert points_in_boxes(pts, np.zeros((0, 7))).shape == (3000, 0)
    assert points_in_boxes(np.zeros((0, 4)), boxes).shape == (0, 6)


def test_enlarge_boxes():
    b = np.array([[1.0, 2.0, 3.0, 4.0, 2.0, 1.0, 0.3]])
    e = enlarge_boxes(b, 0.5)
    assert np.allclose(e[0], [1, 2, 3, 5, 3, 2, 0.3])
    e = enlarge_boxes(b, [0.5, 0.25, 0.0])
    assert np.allclose(e[0], [1, 2, 3, 5, 2.5, 1, 0.3])
    assert np.allclose(enlarge_boxes(b, -1.0)[0, 3:6], [2, 0, 0])  # shrinking stops at zero
    assert b[0, 3] == 4.0  # input untouched
    # a point 0.4 m beyond the front face is inside the box enlarged by 0.5, not the original
    ahead = np.array([[2.4 * math.cos(0.3) + 1, 2.4 * math.sin(0.3) + 2, 3.0]])
    assert not points_in_box(ahead, b[0])[0]
    assert points_in_box(ahead, enlarge_boxes(b, 0.5)[0])[0]
    assert points_in_box(ahead, b[0], margin=0.5)[0]


def _rigid(yaw: float, t) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation_z(yaw)
    out[:3, 3] = t
    return out


def test_transform_boxes_moves_corners_rigidly():
    rng = np.random.default_rng(2)
    boxes = as_boxes(
        np.column_stack([rng.normal(size=(10, 3)) * 5, rng.uniform(0.5, 5, (10, 3)),
                         rng.uniform(-PI, PI, 10)])
    )
    t = _rigid(2.5, [10.0, -3.0, 0.5])
    moved = transform_boxes(boxes, t)
    assert np.all((moved[:, 6] >= -PI) & (moved[:, 6] < PI))
    assert np.allclose(moved[:, 3:6], boxes[:, 3:6])
    expected = corners_3d(boxes) @ t[:3, :3].T + t[:3, 3]
    assert np.allclose(corners_3d(moved), expected, atol=1e-9)
    # the inverse transform brings them back
    back = transform_boxes(moved, np.linalg.inv(t))
    assert np.allclose(back[:, :6], boxes[:, :6], atol=1e-9)
    assert np.allclose(wrap_yaw(back[:, 6] - boxes[:, 6]), 0.0, atol=1e-12)
    # points move with their box
    pts = np.column_stack([rng.uniform(-10, 10, (2000, 2)), rng.uniform(-3, 3, 2000)])
    moved_pts = pts @ t[:3, :3].T + t[:3, 3]
    assert np.array_equal(points_in_boxes(pts, boxes), points_in_boxes(moved_pts, moved))


# --- KITTI conversions on a real calibration --------------------------------------------------


def test_kitti_round_trip_real_calibration(kitti_object_dir):
    t = rect_from_velo(kitti_object_dir / "training" / "calib" / "000000.txt")
    rng = np.random.default_rng(3)
    boxes = as_boxes(
        np.column_stack(
            [rng.uniform(0, 70, 40), rng.uniform(-30, 30, 40), rng.uniform(-2, 1, 40),
             rng.uniform(0.5, 12, (40, 3)), rng.uniform(-PI, PI, 40)]
        )
    )
    loc, hwl, ry = lidar_to_kitti_camera(boxes, t)
    assert np.allclose(hwl, boxes[:, [5, 4, 3]])
    back = kitti_camera_to_lidar(loc, hwl, ry, t)
    assert np.max(np.abs(back[:, :6] - boxes[:, :6])) <= 1e-9
    assert np.max(np.abs(wrap_yaw(back[:, 6] - boxes[:, 6]))) <= 1e-9
    # and camera -> LiDAR -> camera on the frame's own labels
    objs = read_label_objects(kitti_object_dir / "training" / "label_2" / "000000.txt")
    assert objs
    arr = np.array([o[1:] for o in objs])
    lidar = kitti_camera_to_lidar(arr[:, 3:6], arr[:, 0:3], arr[:, 6], t)
    loc2, hwl2, ry2 = lidar_to_kitti_camera(lidar, t)
    assert np.max(np.abs(loc2 - arr[:, 3:6])) <= 1e-9
    assert np.max(np.abs(hwl2 - arr[:, 0:3])) <= 1e-9
    assert np.max(np.abs(wrap_yaw(ry2 - arr[:, 6]))) <= 1e-9


def test_kitti_axes_convention(kitti_object_dir):
    """Camera z (forward) is LiDAR x; the camera bottom centre lies half a height below."""
    t = rect_from_velo(kitti_object_dir / "training" / "calib" / "000000.txt")
    box = kitti_camera_to_lidar([[0.0, 1.65, 20.0]], [[1.5, 1.6, 4.0]], [-PI / 2], t)[0]
    assert box[0] == pytest.approx(20.0, abs=0.5)  # forward
    assert abs(box[1]) < 0.5
    assert box[2] == pytest.approx(-1.65 + 0.75, abs=0.3)  # above the road by half a height
    assert abs(wrap_yaw(box[6])) < 0.05  # ry = -pi/2 faces camera forward: LiDAR yaw 0
    assert np.allclose(box[3:6], [4.0, 1.6, 1.5])


def test_kitti_truck_box_contains_its_lidar_points(kitti_object_dir):
    root = kitti_object_dir / "training"
    t = rect_from_velo(root / "calib" / "000001.txt")
    objs = [o for o in read_label_objects(root / "label_2" / "000001.txt") if o[0] == "Truck"]
    assert len(objs) == 1
    _, h, w, l, x, y, z, ry = objs[0]
    truck = kitti_camera_to_lidar([x, y, z], [h, w, l], ry, t)[0]
    pts = np.fromfile(root / "velodyne" / "000001.bin", dtype=np.float32).reshape(-1, 4)
    assert truck[0] > 60.0  # about 69 m ahead
    inside = points_in_box(pts, truck)
    assert inside.sum() >= 30
    assert points_in_boxes(pts, truck[None])[:, 0].sum() == inside.sum()
    # the heading is right: the box turned by 90 degrees holds (almost) none of them
    turned = truck.copy()
    turned[6] = wrap_yaw(turned[6] + PI / 2)
    assert points_in_box(pts, turned).sum() < inside.sum() / 4
    # and the box is not floating: its bottom is near the lowest in-box points
    zmin = pts[inside, 2].min()
    assert zmin - (truck[2] - truck[5] / 2) < 0.5
