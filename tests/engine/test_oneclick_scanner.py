"""The scanner's ring spacing, read from the points, widens the growing radius for a scanner
whose rings lie further apart (nuScenes' 32 beams) and leaves a 64-beam scanner's as it was."""

from __future__ import annotations

import numpy as np
import pytest

from sane.io import load_dataset
from sane.oneclick import OneClickParams, build_context
from sane.oneclick.scanner import ring_spacing
from sane.oneclick.store import context_from_bytes, context_to_bytes


def _spinning_scan(n_rings: int, step_deg: float, top_deg: float = 2.0, sensor_height: float = 1.73):
    """Returns of a spinning scanner on flat ground with a ring of walls 30 m away."""
    el = np.deg2rad(top_deg - step_deg * np.arange(n_rings))
    az = np.deg2rad(np.arange(0.0, 360.0, 0.09))
    E, A = np.meshgrid(el, az, indexing="ij")
    ground = np.where(E < 0, sensor_height / np.tan(-np.minimum(E, -1e-6)), np.inf)
    rng = np.minimum(ground, 30.0)  # the walls stop the beams that would meet the road beyond
    xyz = np.stack([rng * np.cos(A), rng * np.sin(A), rng * np.tan(E)], axis=-1).reshape(-1, 3)
    return xyz


@pytest.mark.parametrize("n_rings,step", [(64, 0.42), (32, 1.33), (16, 2.0)])
def test_the_spacing_of_a_spinning_scanner(n_rings, step):
    got = np.rad2deg(ring_spacing(_spinning_scan(n_rings, step)))
    assert got == pytest.approx(step, rel=0.1)


def test_no_rings_no_estimate():
    assert ring_spacing(np.zeros((0, 3))) == 0.0
    assert ring_spacing(np.full((50, 3), 10.0)) == 0.0  # too few returns
    scan = _spinning_scan(32, 1.33)
    scan[::7] = np.nan  # a driver's dropped returns are left out, not propagated
    assert np.rad2deg(ring_spacing(scan)) == pytest.approx(1.33, rel=0.1)


def test_the_radius_follows_the_scanner():
    prm = OneClickParams()
    dense = build_context(_spinning_scan(64, 0.42), params=prm)
    sparse = build_context(_spinning_scan(32, 1.33), params=prm)
    assert dense.radius_per_metre(prm) == prm.radius_per_metre  # 64 beams: the parameter stands
    assert sparse.radius_per_metre(prm) == pytest.approx(prm.ring_gap_factor * np.deg2rad(1.33), rel=0.1)
    assert sparse.radius_per_metre(prm) > prm.radius_per_metre
    off = OneClickParams(ring_gap_factor=0.0)
    assert sparse.radius_per_metre(off) == off.radius_per_metre


def test_a_stored_context_keeps_the_spacing():
    scan = _spinning_scan(32, 1.33)
    ctx = build_context(scan)
    again = context_from_bytes(context_to_bytes(ctx), scan)
    assert again.ring_spacing == ctx.ring_spacing > 0


def test_real_scanners(kitti_object_dir, nuscenes_dir):
    kitti = load_dataset(kitti_object_dir)[0].frames[0]
    nus = load_dataset(nuscenes_dir)[0].frames[0]
    k, n = np.rad2deg(ring_spacing(kitti.points)), np.rad2deg(ring_spacing(nus.points))
    assert 0.35 <= k <= 0.7  # HDL-64E: 0.33-0.5 deg between rings, a ring missed now and then
    assert 1.2 <= n <= 1.7  # HDL-32E: 1.33 deg


@pytest.mark.parametrize("name", ["ring_gap_factor", "complete_factor", "complete_max_radius",
                                  "complete_top_margin", "complete_min_share"])
def test_negative_settings_are_refused(name):
    from sane.errors import InputError

    with pytest.raises(InputError, match=name):
        OneClickParams(**{name: -1.0})
    with pytest.raises(InputError, match=name):
        OneClickParams(**{name: float("nan")})
