"""The engine's parameter dataclasses as a table (key, type, default, unit, meaning) read from the
classes themselves, and user overrides checked against them (issue 26)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import pytest

from sane.errors import InputError
from sane.oneclick import OneClickParams
from sane.paramdoc import check_overrides, conventions, describe, unit_of
from sane.tracking import TrackingParams


@pytest.mark.parametrize("cls", [OneClickParams, TrackingParams])
def test_every_field_is_listed_with_its_default_and_a_meaning(cls):
    params = describe(cls)
    assert [p.name for p in params] == [f.name for f in fields(cls)]
    defaults = cls()
    for p in params:
        assert p.doc, f"{cls.__name__}.{p.name} has no docstring: the admin would list it without a meaning"
        value = getattr(defaults, p.name)
        assert p.default == value or (isinstance(value, float) and math.isnan(value))
    assert {p.section for p in params} - {""}, "the # --- section --- comments are read"


def test_units_come_from_the_docstrings():
    one = {p.name: p for p in describe(OneClickParams)}
    track = {p.name: p for p in describe(TrackingParams)}
    assert (one["radius"].unit, one["radius"].default_json, one["radius"].kind) == ("m", "0.45", "number")
    assert one["angle_step_deg"].unit == "deg"  # from the name
    assert one["ray_pixels"].unit == "px"  # "Pixels around ..."
    assert one["lane_half_width"].unit == "m"  # "Metres from ..."
    assert one["min_points"].unit == "" and one["min_points"].kind == "integer"
    assert one["use_size_priors"].kind == "true/false" and one["use_size_priors"].default_json == "true"
    assert one["sight_lateral"].default_json == "[0.2, 0.5, 0.8]"
    assert track["accel_std"].unit == "m/s^2" and track["size_std"].unit == "m/sqrt(s)"
    assert track["heading_travel_std"].unit == "rad"  # "(rad; 0: off)"
    assert track["padding"].unit == "m" and track["dt"].unit == "s" and track["heading_step"].unit == "rad"
    assert track["heading_chord_frames"].unit == ""  # frames, not the metres of the next field
    assert track["dist_tolerance"].default_json == "inf"
    assert track["padding"].section.startswith("greedy search")
    assert conventions(TrackingParams) == "Lengths are metres, angles radians, times seconds."
    assert unit_of("x", "Speed (m/s, world frame) from which") == "m/s"
    assert unit_of("x", "Share of the object's height") == ""


def test_overrides_are_checked_key_by_key_and_by_the_class():
    assert check_overrides(OneClickParams, {"radius": 0.5, "sight_heights": [0.4]}, "one-click").radius == 0.5
    assert check_overrides(TrackingParams, None, "tracking") == TrackingParams()
    assert check_overrides(TrackingParams, {"padding": 2}, "tracking").padding == 2  # an int for a float is fine
    cases = [
        ({"radiuss": 0.5}, "unknown key 'radiuss' (did you mean 'radius'?)"),
        ({"radius": "0.5"}, 'radius must be number in m like its default 0.45, got "0.5"'),
        ({"radius": True}, "radius must be number"),
        ({"radius": float("nan")}, "radius must be number"),
        ({"min_points": 2.5}, "min_points must be integer like its default 5, got 2.5"),
        ({"use_size_priors": 1}, "use_size_priors must be true/false"),
        ({"sight_heights": [0.4, "x"]}, "sight_heights must be list of numbers"),
        ({"mode": "kmeans"}, "one-click: mode must be 'grow' or 'dbscan'"),  # the class's own check
        ({"radius": -1.0}, "one-click: radius must be positive"),
    ]
    for data, message in cases:
        with pytest.raises(InputError) as exc:
            check_overrides(OneClickParams, data, "one-click")
        assert message in exc.value.reason, (data, exc.value.reason)
    with pytest.raises(InputError, match="tracking: tracking params: dt must be > 0"):
        check_overrides(TrackingParams, {"dt": 0}, "tracking")
    with pytest.raises(InputError, match="must be a JSON object of key: value, not list"):
        check_overrides(TrackingParams, [1, 2], "tracking")


def test_a_new_parameter_is_listed_and_checked_without_any_copy():
    @dataclass
    class Knobs:
        """Knobs.

        Lengths are metres."""

        # --- one section ---
        width: float = 1.5
        """Width (m) of the thing."""
        count: int = 3

    params = describe(Knobs)
    assert [(p.name, p.unit, p.default_json, p.section) for p in params] == \
        [("width", "m", "1.5", "one section"), ("count", "", "3", "one section")]
    assert conventions(Knobs) == "Lengths are metres."
    with pytest.raises(InputError, match="unknown key 'height'"):
        check_overrides(Knobs, {"height": 1}, "knobs")
