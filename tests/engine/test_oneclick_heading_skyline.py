"""Which end is the front when one end is seen as a face: the skyline of the end thirds, and a
bonnet far below the roof when only one end and the middle are seen (round 2 of issue 16)."""

from __future__ import annotations

import numpy as np

from sane.oneclick import OneClickParams
from sane.oneclick.heading import end_heights, orient_box

GROUND_Z = -1.73


def _van_seen_from_behind(rear_x: float = -15.0, length: float = 5.0, n_face: int = 4000, seed: int = 0):
    """A van driving away from the sensor along -x: its rear face (full height, densely seen)
    at ``rear_x``, a thin roof line behind it, and a cab that slopes from the roof (2.0 m) down
    to 1.0 m over the front 1.6 m. Returns the points (x, y, z) and the heights above ground."""
    rng = np.random.default_rng(seed)
    face = np.column_stack([np.full(n_face, rear_x) + rng.uniform(-0.05, 0.0, n_face),
                            rng.uniform(-0.9, 0.9, n_face), rng.uniform(0.3, 2.0, n_face)])
    front_x = rear_x - length
    cab_start = front_x + 1.6
    rx = np.arange(cab_start, rear_x, 0.1)
    roof = np.column_stack([rx, np.zeros(rx.size), np.full(rx.size, 2.0)])
    cx = np.arange(front_x, cab_start, 0.1)
    cab = np.column_stack([cx, np.zeros(cx.size), 1.0 + 1.0 * (cx - front_x) / 1.6])
    pts = np.vstack([face, roof, cab])
    hag = pts[:, 2].copy()
    pts[:, 2] += GROUND_Z
    return pts, hag, np.array([rear_x - length / 2.0, 0.0, GROUND_Z + 1.0, length, 1.9, 2.0, 0.0])


def test_a_dense_rear_face_is_no_bonnet():
    pts, hag, box = _van_seen_from_behind()  # box yaw 0: its +yaw end is the van's rear
    # the 90th percentile of every point takes the many low points of the face for a low end ...
    rear_p, _, front_p = end_heights(pts, hag, box, 3)
    assert front_p < rear_p  # (the +yaw end, the van's rear, looks the lower: wrong)
    # ... the skyline does not
    rear_s, _, front_s = end_heights(pts, hag, box, 3, column=0.5)
    assert front_s > rear_s + 0.2
    out, cue = orient_box(box, pts, hag, "Van", OneClickParams())
    assert cue == "profile"
    assert np.cos(out[6] - np.pi) > 0.99  # it faces -x, away from the sensor
    old, _ = orient_box(box, pts, hag, "Van", OneClickParams(heading_column=0.0))
    assert np.cos(old[6]) > 0.99  # the percentile alone turned it round


def test_one_end_far_below_the_middle_is_a_bonnet():
    # an oncoming car's front and middle seen, its rear hidden behind the roof
    rng = np.random.default_rng(1)
    x = rng.uniform(20.0, 22.6, 600)  # the box runs 20 (front, toward the sensor) .. 24 (rear)
    top = np.where(x < 21.3, 0.9, 1.45)
    hag = rng.uniform(0.3, 1.0, x.size) * top
    pts = np.column_stack([x, rng.uniform(-0.8, 0.8, x.size), hag + GROUND_Z])
    box = np.array([22.0, 0.0, GROUND_Z + 0.75, 4.0, 1.7, 1.45, 0.0])  # +yaw end is the rear
    rear, mid, front = end_heights(pts, hag, np.r_[box[:6], np.pi], 3)
    assert np.isnan(front) or np.isnan(rear)
    out, cue = orient_box(box, pts, hag, "Car", OneClickParams())
    assert cue == "bonnet"
    assert np.cos(out[6] - np.pi) > 0.99  # facing the sensor
    off, cue_off = orient_box(box, pts, hag, "Car", OneClickParams(heading_bonnet_drop=0.0))
    assert cue_off == "prior" and np.cos(off[6]) > 0.99
    # a boot lid is not that far below the roof: no cue, the prior stays
    hag_boot = rng.uniform(0.3, 1.0, x.size) * np.where(x < 21.3, 1.3, 1.45)
    pts_boot = np.column_stack([pts[:, :2], hag_boot + GROUND_Z])
    _, cue_boot = orient_box(box, pts_boot, hag_boot, "Car", OneClickParams())
    assert cue_boot == "prior"
