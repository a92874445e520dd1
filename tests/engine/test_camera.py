"""sane.camera: projection, near-plane clipping, pixel rays, JSON round trip, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from sane.camera import NEAR, Camera, kitti_camera
from sane.errors import InputError
from sane.scene import Calibration

# KITTI-like camera 2 (values of object frame 000000), LiDAR x forward -> camera z forward
P2 = np.array([[707.0493, 0.0, 604.0814, 45.75831],
               [0.0, 707.0493, 180.5066, -0.3454157],
               [0.0, 0.0, 1.0, 0.004981016]])
RECT_FROM_VELO = np.array([[0.0, -1.0, 0.0, -0.02],
                           [0.0, 0.0, -1.0, -0.06],
                           [1.0, 0.0, 0.0, -0.33],
                           [0.0, 0.0, 0.0, 1.0]])


@pytest.fixture
def calib():
    return Calibration(RECT_FROM_VELO.copy(), P2.copy())


@pytest.fixture
def cam(calib):
    return kitti_camera(calib)


def test_kitti_camera_fields(cam, calib):
    assert cam.name == "image_2" and (cam.width, cam.height) == (1242, 375)
    np.testing.assert_array_equal(cam.projection, calib.P2)
    np.testing.assert_array_equal(cam.cam_from_lidar, calib.rect_from_velo)
    assert (kitti_camera(calib, 640, 480, name="x").width, kitti_camera(calib, 640, 480).height) \
        == (640, 480)


def test_project_points_agrees_with_calibration(cam, calib):
    xyz = np.random.default_rng(0).normal(size=(200, 4)) * [10, 10, 2, 1] + [25, 0, 0, 0]
    uv, depth = cam.project_points(xyz.astype(np.float32))
    uv_ref, depth_ref = calib.project(xyz.astype(np.float32))
    np.testing.assert_allclose(uv, uv_ref, atol=1e-9)
    np.testing.assert_allclose(depth, depth_ref, atol=1e-12)
    vis = cam.visible_points(xyz)
    np.testing.assert_array_equal(vis, calib.in_image(xyz, min_depth=NEAR))
    assert vis.any() and not vis.all()


def test_pixel_ray_round_trip(cam):
    for u, v in [(0.0, 0.0), (604.0, 180.0), (1241.5, 374.5), (-50.0, 900.0)]:
        origin, direction = cam.pixel_ray(u, v)
        assert np.isclose(np.linalg.norm(direction), 1.0)
        pts = origin + np.array([1.0, 7.5, 60.0])[:, None] * direction
        uv, depth = cam.project_points(pts)
        np.testing.assert_allclose(uv, [[u, v]] * 3, atol=1e-6)
        assert np.all(np.diff(depth) > 0) and depth[0] > 0
    origin, _ = cam.pixel_ray(10, 10)
    assert np.isclose(cam.project_points(origin)[1][0], 0.0, atol=1e-9)  # the camera centre


def test_box_in_front_has_12_edges_and_a_rectangle(cam):
    box = np.array([[15.0, 1.0, -0.8, 4.0, 1.8, 1.5, 0.4]])
    (edges,) = cam.box_edges(box)
    assert edges.shape == (12, 2, 2) and np.isfinite(edges).all()
    rect = cam.box_rectangles(box)[0]
    from sane.boxes import corners_3d
    uv, _ = cam.project_points(corners_3d(box)[0])
    np.testing.assert_allclose(rect, [*uv.min(axis=0), *uv.max(axis=0)], atol=1e-9)
    assert cam.sees(box)[0] == pytest.approx(1.0)


def test_box_behind_the_camera(cam):
    box = [[-12.0, 0.0, 0.0, 4.0, 1.8, 1.5, 0.0]]
    (edges,) = cam.box_edges(box)
    assert edges.shape == (0, 2, 2)
    assert np.isnan(cam.box_rectangles(box)).all()
    assert cam.sees(box)[0] == 0.0


def test_box_straddling_the_near_plane_is_clipped(cam):
    box = np.array([[0.5, 0.3, -0.5, 6.0, 2.0, 1.5, 0.2]])
    (edges,) = cam.box_edges(box)
    assert 0 < edges.shape[0] < 12 and np.isfinite(edges).all()
    rect = cam.box_rectangles(box)[0]
    assert np.isfinite(rect).all()
    assert 0 <= rect[0] <= rect[2] <= cam.width and 0 <= rect[1] <= rect[3] <= cam.height
    assert 0 < cam.sees(box)[0] < 1


def test_clipped_end_is_the_near_plane_crossing(cam):
    # one edge along the optical axis from 1 m behind to 5 m ahead: the clip point is at NEAR
    box = np.array([[2.0 - 0.33, 0.0, 0.0, 6.0, 0.5, 0.5, 0.0]])  # x from -1.33 to 4.67
    (edges,) = cam.box_edges(box)
    assert edges.shape == (8, 2, 2)  # 4 along-heading edges clipped, the front face whole
    expected = []
    for y in (-0.25, 0.25):
        for z in (-0.25, 0.25):
            h = cam.projection @ cam.cam_from_lidar
            # the point on the segment whose homogeneous depth is NEAR
            x = (NEAR - h[2, 1] * y - h[2, 2] * z - h[2, 3]) / h[2, 0]
            expected.append(cam.project_points([[x, y, z]])[0][0])
    got = {tuple(np.round(p, 6)) for p in edges.reshape(-1, 2)}
    for p in expected:
        assert tuple(np.round(p, 6)) in got


def test_box_outside_the_image_gives_nan(cam):
    box = [[5.0, 40.0, 0.0, 2.0, 2.0, 2.0, 0.0]]  # far to the left, in front
    assert cam.box_edges(box)[0].shape == (12, 2, 2)
    assert np.isnan(cam.box_rectangles(box)).all()
    assert cam.sees(box)[0] == 0.0


def test_several_boxes_and_none(cam):
    boxes = [[15.0, 0, 0, 4, 2, 1.5, 0], [-15.0, 0, 0, 4, 2, 1.5, 0], [0.5, 0, 0, 6, 2, 1.5, 0]]
    rects = cam.box_rectangles(boxes)
    assert rects.shape == (3, 4)
    assert np.isfinite(rects[[0, 2]]).all() and np.isnan(rects[1]).all()
    assert [e.shape[0] for e in cam.box_edges(boxes)][:2] == [12, 0]
    assert cam.box_rectangles(np.zeros((0, 7))).shape == (0, 4)
    assert cam.box_edges(np.zeros((0, 7))) == []
    assert cam.sees(np.zeros((0, 7))).shape == (0,)


def test_dict_round_trip(cam):
    d = cam.to_dict()
    assert set(d) == {"name", "width", "height", "projection", "cam_from_lidar"}
    assert len(d["projection"]) == 12 and len(d["cam_from_lidar"]) == 16
    back = Camera.from_dict(d)
    np.testing.assert_array_equal(back.projection, cam.projection)
    np.testing.assert_array_equal(back.cam_from_lidar, cam.cam_from_lidar)
    assert (back.name, back.width, back.height) == (cam.name, cam.width, cam.height)


@pytest.mark.parametrize("change, match", [
    ({"projection": [1.0] * 11}, "12 numbers"),
    ({"cam_from_lidar": [0.0] * 16}, "last row"),
    ({"projection": [float("nan")] * 12}, "NaN"),
    ({"projection": [0.0] * 12}, "degenerate"),
    ({"width": 0}, "width"),
    ({"height": -3}, "height"),
    ({"width": 12.5}, "width"),
    ({"height": True}, "height"),
    ({"name": ""}, "name"),
    ({"projection": "abc"}, "numbers"),
])
def test_bad_cameras_refused(cam, change, match):
    d = {**cam.to_dict(), **change}
    with pytest.raises(InputError, match=match):
        Camera.from_dict(d)


def test_from_dict_missing_key(cam):
    d = cam.to_dict()
    del d["cam_from_lidar"]
    with pytest.raises(InputError, match="cam_from_lidar"):
        Camera.from_dict(d)
    with pytest.raises(InputError):
        Camera.from_dict([1, 2])


def test_bad_inputs_refused(cam):
    with pytest.raises(InputError):
        cam.project_points(np.zeros((4, 2)))
    with pytest.raises(InputError):
        cam.project_points([[1.0, np.nan, 0.0]])
    with pytest.raises(InputError):
        cam.box_rectangles([[1.0, 2.0, 3.0]])
    with pytest.raises(InputError):
        cam.box_edges([[np.inf, 0, 0, 1, 1, 1, 0]])
    with pytest.raises(InputError):
        cam.pixel_ray(np.nan, 3)
    with pytest.raises(InputError):
        cam.pixel_ray("a", 3)
