"""Which end is the front: the height profile of a vehicle, the user's heading, the +x prior."""

from __future__ import annotations

import numpy as np
import pytest

from sane.errors import InputError
from sane.ground import GroundModel
from sane.oneclick import OneClickParams
from sane.oneclick.fit import fit_cluster
from sane.oneclick.heading import end_heights, orient_box, traffic_prior

GROUND_Z = -1.7


def _car_points(front_sign: float = 1.0, yaw: float = 0.0, centre=(14.0, 6.0), n: int = 3000, seed: int = 0):
    """A car's surface, 4.2 x 1.7 m: a low bonnet over its front 1.3 m, the roof (1.45 m) behind,
    the front toward ``front_sign`` * its local +x, then turned by ``yaw`` and moved to ``centre``."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2.1, 2.1, n)
    y = rng.uniform(-0.85, 0.85, n)
    front = x * front_sign > 0.8  # the bonnet
    top = np.where(front, 0.9, 1.45)
    z = rng.uniform(0.35, 1.0, n) * top
    c, s = np.cos(yaw), np.sin(yaw)
    xy = np.column_stack([x, y]) @ np.array([[c, s], [-s, c]]) + centre
    return np.column_stack([xy, z + GROUND_Z])


def _box(yaw: float, centre=(14.0, 6.0)) -> np.ndarray:
    return np.array([centre[0], centre[1], GROUND_Z + 0.75, 4.2, 1.7, 1.45, yaw])


def _err_deg(a: float, b: float) -> float:
    return abs(np.rad2deg((a - b + np.pi) % (2 * np.pi) - np.pi))


@pytest.mark.parametrize("truth", [0.0, np.pi, 2.0, -1.2, 0.5])
@pytest.mark.parametrize("start", [0.0, np.pi])
def test_the_lower_end_is_the_front(truth, start):
    pts = _car_points(yaw=truth)
    hag = pts[:, 2] - GROUND_Z
    box = _box(truth + start)  # the fit's line, either way round
    out, cue = orient_box(box, pts, hag, "Car", OneClickParams())
    assert cue == "profile"
    assert _err_deg(out[6], truth) < 1.0
    assert np.allclose(out[:6], box[:6])
    rear, _, front = end_heights(pts, hag, out, 3)
    assert front < rear - 0.3


def test_the_users_heading_wins_and_without_a_profile_the_box_faces_plus_x():
    pts = _car_points(yaw=0.0)
    hag = pts[:, 2] - GROUND_Z
    prm = OneClickParams()
    out, cue = orient_box(_box(0.0), pts, hag, "Car", prm, yaw_hint=np.pi - 0.2)
    assert cue == "hint" and _err_deg(out[6], np.pi) < 1.0
    # only the near end seen (an end-on car): no profile, the prior decides
    end = pts[pts[:, 0] < 12.5]
    out, cue = orient_box(_box(np.pi), end, end[:, 2] - GROUND_Z, "Car", prm)
    assert cue == "prior" and np.cos(out[6]) > 0
    # people show no profile: the prior, whatever the points
    out, cue = orient_box(_box(np.pi), pts, hag, "Pedestrian", prm)
    assert cue == "prior" and np.cos(out[6]) > 0
    # switched off: the old behaviour, the +x half
    out, cue = orient_box(_box(np.pi), pts, hag, "Car", OneClickParams(heading_from_shape=False))
    assert np.cos(out[6]) > 0


def test_traffic_side_prior():
    left = _box(0.0, centre=(20.0, 6.0))
    right = _box(0.0, centre=(20.0, -6.0))
    assert traffic_prior(left, OneClickParams(traffic_side="right")) == -1.0  # oncoming lanes
    assert traffic_prior(right, OneClickParams(traffic_side="right")) == 1.0
    assert traffic_prior(right, OneClickParams(traffic_side="left")) == -1.0
    assert traffic_prior(left, OneClickParams()) == 1.0  # default "none": +x
    end = _car_points(yaw=np.pi, centre=(20.0, 6.0))
    end = end[end[:, 0] < 18.5]
    out, cue = orient_box(_box(0.0, centre=(20.0, 6.0)), end, end[:, 2] - GROUND_Z, "Car",
                          OneClickParams(traffic_side="right"))
    assert cue == "traffic" and np.cos(out[6]) < 0
    with pytest.raises(InputError):
        OneClickParams(traffic_side="middle")


@pytest.mark.parametrize("truth", [0.0, np.pi, 2.0, -1.2])
def test_fit_cluster_gives_the_full_heading(truth):
    pts = _car_points(yaw=truth, n=4000)
    fit = fit_cluster(pts, GroundModel.flat(GROUND_Z), OneClickParams(), class_name="Car")
    assert fit.diagnostics["heading_cue"] == "profile"
    assert _err_deg(fit.box[6], truth) < 5.0
    assert -np.pi <= fit.box[6] < np.pi
