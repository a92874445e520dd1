"""The sensor profile measured from the points recovers the scanner that was simulated: 32, 64 and 128
beams, other fields of view, mounting heights and ranges; merged scanners and sectors are told."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.errors import InputError
from sane.oneclick import OneClickParams, build_context
from sane.oneclick.store import context_from_bytes, context_to_bytes
from sane.sensor import PROFILE_VERSION, SensorProfile, measure_profile, pick_frames, ring_ladder
from sane.synthetic import ELEVATIONS_DEG, SyntheticConfig, beam_elevations, make_scene

FAST = dict(horizontal_resolution=0.2, n_frames=3, seed=4)

# (beams, top, bottom, mounting height, max range): an HDL-32E, KITTI's HDL-64E at two heights, a 128-beam unit
SCANNERS = {
    "32 beams": (32, 10.67, -30.67, 1.84, 100.0),
    "64 beams (HDL-64E)": (64, 2.0, -24.8, 1.73, 100.0),
    "64 beams, higher": (64, 2.0, -24.8, 2.1, 120.0),
    "128 beams": (128, 15.0, -25.0, 2.0, 200.0),
}
_scenes: dict = {}


def _frames(beams, top, bottom, height, max_range, **extra):
    key = (beams, top, bottom, height, max_range, tuple(sorted(extra.items())))
    if key not in _scenes:
        cfg = SyntheticConfig(beams=beams, elevation_top=top, elevation_bottom=bottom, sensor_height=height,
                              max_range=max_range, **{**FAST, **extra})
        _scenes[key] = [f.points for f in make_scene(cfg).frames]
    return _scenes[key]


@pytest.fixture(scope="module", params=list(SCANNERS), ids=list(SCANNERS))
def simulated(request):
    spec = SCANNERS[request.param]
    return spec, measure_profile(_frames(*spec))


def test_the_profile_recovers_the_simulated_scanner(simulated):
    (beams, top, bottom, height, max_range), p = simulated
    assert p.beams == beams
    assert p.elevation_top_deg == pytest.approx(top, abs=0.15)
    assert p.elevation_bottom_deg == pytest.approx(bottom, abs=0.15)
    assert len(p.ring_elevations_deg) == beams
    assert p.mounting_height == pytest.approx(height, abs=0.05)  # the road has bumps and a 2 % grade
    assert 0.9 * max_range <= p.range_max <= max_range + 0.1
    assert p.full_turn and p.azimuth_start_deg is None
    assert p.intensity_scale == "0..1" and not p.merged
    steps = np.diff(beam_elevations(beams, top, bottom)[::-1])
    assert steps.min() - 0.01 <= p.ring_spacing_deg <= steps.max() + 0.01
    assert p.ring_step_min_deg == pytest.approx(steps.min(), rel=0.05)
    assert p.ring_step_max_deg == pytest.approx(steps.max(), rel=0.05)
    # evenly spread beams read as uniform; the HDL-64E's two blocks (1/3 and 1/2 deg) do not
    assert p.ring_pattern == ("blocks" if beams == 64 else "uniform")
    assert p.points_min <= p.points_per_frame <= p.points_max and p.frames == 3


def test_the_default_scanner_is_still_the_hdl64e():
    assert SyntheticConfig().beams == 64
    np.testing.assert_array_equal(beam_elevations(), ELEVATIONS_DEG)
    np.testing.assert_allclose(beam_elevations(32, 10.0, -20.0), np.linspace(10.0, -20.0, 32))


@pytest.mark.parametrize("changes", [dict(beams=1), dict(beams=2.5), dict(elevation_top=-30.0),
                                     dict(elevation_bottom=-95.0)])
def test_bad_scanners_are_refused(changes):
    with pytest.raises(InputError):
        SyntheticConfig(**changes).validate()


def test_lost_returns_do_not_lose_rings():
    """The default 10 % of returns lost: a column of one return per ring lacks some rings; the
    ladder is read where two returns per ring keep every ring."""
    p = measure_profile(_frames(128, 15.0, -25.0, 2.0, 200.0, dropout=0.1))
    assert p.beams == 128


def _interleaved(shift_deg: float):
    """Two 32-beam scanners at one place, the second's rings ``shift_deg`` below the first's."""
    a = _frames(32, 15.0, -25.0, 1.73, 100.0)
    b = _frames(32, 15.0 - shift_deg, -25.0 - shift_deg, 1.73, 100.0)
    return [np.concatenate([x, y]) for x, y in zip(a, b)]


def test_two_interleaved_scanners_are_told():
    p = measure_profile(_interleaved(0.33))  # a quarter of their 1.29 deg spacing
    assert p.merged and p.ring_pattern == "irregular"
    assert p.beams == 64
    assert any("interleaved" in n for n in p.notes)
    assert "merged" in p.summary()


def test_a_sector_scanner():
    front = []
    for pts in _frames(64, 2.0, -24.8, 1.73, 100.0)[:2]:
        az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
        front.append(pts[np.abs(az) < 60.0])
    p = measure_profile(front)
    assert p.azimuth_coverage_deg == pytest.approx(120.0, abs=2.0) and not p.full_turn
    assert p.azimuth_start_deg == pytest.approx(-60.0, abs=1.0)
    assert p.azimuth_end_deg == pytest.approx(60.0, abs=1.0)
    rear = [pts[np.abs(np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))) > 150.0]
            for pts in _frames(64, 2.0, -24.8, 1.73, 100.0)[:2]]
    p = measure_profile(rear)  # the sector runs across the +-180 deg seam
    assert p.azimuth_start_deg == pytest.approx(150.0, abs=1.0)
    assert p.azimuth_end_deg == pytest.approx(-150.0, abs=1.0)


@pytest.mark.parametrize("scale,values,step", [
    ("0..1", np.arange(0, 100) / 100.0, 0.01),
    ("0..255", np.arange(0, 256, dtype=np.float64), 1.0),
    ("0..65535", np.arange(0, 65536, 257, dtype=np.float64), 257.0),
])
def test_the_intensity_scale(scale, values, step):
    pts = _frames(32, 10.67, -30.67, 1.84, 100.0)[0].copy()
    pts[:, 3] = np.resize(values, pts.shape[0])
    p = measure_profile([pts])
    assert p.intensity_scale == scale
    assert p.intensity_max == pytest.approx(values.max())
    assert p.intensity_step == pytest.approx(step, rel=1e-4)
    assert measure_profile([pts[:, :3]]).intensity_scale == "none"


def test_the_profile_is_plain_json_and_versioned():
    p = measure_profile(_frames(32, 10.67, -30.67, 1.84, 100.0))
    data = json.loads(json.dumps(p.to_dict()))
    assert SensorProfile.from_dict(data) == p
    assert data["version"] == PROFILE_VERSION
    with pytest.raises(InputError, match="version"):
        SensorProfile.from_dict({**data, "version": PROFILE_VERSION + 1})
    with pytest.raises(InputError, match="unknown"):
        SensorProfile.from_dict({**data, "lasers": 32})
    with pytest.raises(InputError):
        SensorProfile.from_dict([1, 2])


def test_no_rings_no_ring_figures():
    rng = np.random.default_rng(0)
    cloud = np.c_[rng.uniform(-40, 40, (20000, 2)), rng.uniform(-3, 3, 20000), rng.uniform(0, 1, 20000)]
    p = measure_profile([cloud.astype(np.float32)])
    assert p.beams == 0 and p.elevation_top_deg is None and p.ring_elevations_deg == ()
    assert any("no ring structure" in n for n in p.notes)
    assert "beams unknown" in p.summary()
    assert ring_ladder([np.zeros((0, 3))]) is None


def test_bad_input():
    with pytest.raises(InputError):
        measure_profile([])
    with pytest.raises(InputError):
        measure_profile([np.zeros((10, 2))])


def test_a_few_frames_spread_over_the_scene():
    assert pick_frames(3) == [0, 1, 2]
    assert pick_frames(50) == [0, 12, 24, 37, 49]
    assert pick_frames(0) == []


def test_the_context_takes_the_ring_spacing_from_the_profile():
    pts = _frames(32, 10.67, -30.67, 1.84, 100.0)[0]
    own = build_context(pts)  # no profile: read from the frame, as before
    assert np.rad2deg(own.ring_spacing) == pytest.approx(1.333, rel=0.05) and own.sensor is None
    profile = SensorProfile(ring_spacing_deg=2.0, beams=32)
    ctx = build_context(pts, sensor=profile)
    assert ctx.sensor is profile and ctx.ring_spacing == pytest.approx(np.deg2rad(2.0))
    prm = OneClickParams()
    assert ctx.radius_per_metre(prm) == pytest.approx(prm.ring_gap_factor * np.deg2rad(2.0))
    again = context_from_bytes(context_to_bytes(ctx), pts)  # a stored context keeps its profile
    assert again.sensor == profile and again.ring_spacing == ctx.ring_spacing
    unknown = build_context(pts, sensor=SensorProfile())  # a profile that saw no rings: the frame's
    assert unknown.ring_spacing == own.ring_spacing


def test_the_old_import_still_works():
    from sane.oneclick.scanner import ring_spacing as old
    from sane.sensor import ring_spacing

    assert old is ring_spacing
