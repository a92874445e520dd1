"""The knobs of a synthetic sequence, with defaults that give KITTI-like frames."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sane.errors import InputError


@dataclass(frozen=True)
class SyntheticConfig:
    """Everything that decides a synthetic sequence; the same config gives identical arrays.

    World: a straight four-lane road along world +x (two lanes each way, a bike lane, a parking
    strip and a sidewalk on each side, building facades behind), the ego vehicle starting in the
    inner right-hand lane at the world origin, heading +x. Frame 0's LiDAR frame *is* the world
    frame (its pose is the identity); the road surface under the sensor is at z = -sensor_height.
    """

    seed: int = 0
    n_frames: int = 10
    frame_rate: float = 10.0  # Hz; frame k is at k / frame_rate seconds

    # --- objects (rejection-sampled: none intersects another, a wall or the ego path) ------------
    n_cars: int = 16  # Car; ``parked_fraction`` of them park along the kerb, the rest drive
    n_vans: int = 2  # Van
    n_trucks: int = 1  # Truck
    n_pedestrians: int = 8  # walk along the sidewalks (~1.2 m/s), some stand
    n_cyclists: int = 3  # ride in the bike lanes (3-6 m/s)
    parked_fraction: float = 0.5
    n_walls: int = 8  # building facades: long thin boxes beside the road
    n_poles: int = 12  # lamp / sign posts (cylinders, some with a sign plate)
    clutter: int = 10  # vegetation: bushes and trees (porous clusters of spheres)

    # --- ego motion --------------------------------------------------------------------------
    ego_speed: float = 8.0  # m/s along the ego heading
    ego_yaw_rate: float = 0.0  # rad/s, > 0 turns left; the sensor stays level (yaw-only poses)

    # --- ground: z = -sensor_height + slope plane + smooth bumps ------------------------------
    slope: float = 0.02  # grade (rise per metre) in a random direction
    bumps: float = 0.1  # amplitude bound of the smooth bumps, metres (wavelengths 12-40 m)
    road: bool = True  # lane markings, kerb-side sidewalk and terrain reflectivities on the ground

    # --- sensor: a Velodyne HDL-64E like KITTI's (other beam counts and fields of view on request) -
    beams: int = 64  # lasers; with the default field of view the HDL-64E's two blocks, else evenly spread
    elevation_top: float = 2.0  # degrees, the top beam
    elevation_bottom: float = -24.8  # degrees, the bottom beam
    horizontal_resolution: float = 0.17  # degrees between azimuth columns (KITTI at 10 Hz ~0.17)
    max_range: float = 100.0  # metres; farther surfaces give no return
    sensor_height: float = 1.73  # metres above the road
    noise: float = 0.02  # range noise, Gaussian sigma in metres
    dropout: float = 0.1  # probability that a return is lost
    intensity_noise: float = 0.04  # Gaussian sigma of the reflectance around a surface's value

    # --- labels ------------------------------------------------------------------------------
    min_label_points: int = 1  # an object is labelled in a frame when this many of its returns
    #                            lie inside its box

    def replace(self, **changes) -> SyntheticConfig:
        """A copy with some fields changed (unknown names raise InputError)."""
        return make_config(self, **changes)

    def validate(self) -> SyntheticConfig:
        """Raise InputError on values that cannot describe a sequence; return self."""

        def bad(name, rule):
            value = getattr(self, name)
            return InputError(f"synthetic config: {name} must be {rule}, got {value!r}")

        for name in FIELDS - {"road"}:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, _NUMBER):
                raise bad(name, "a number")
            if not np.isfinite(value):
                raise bad(name, "finite")
        for name in ("seed", "n_frames", "beams", *_COUNTS):
            if int(getattr(self, name)) != getattr(self, name):
                raise bad(name, "an integer")
        for name in ("seed", *_COUNTS, "noise", "bumps", "intensity_noise", "ego_speed"):
            if getattr(self, name) < 0:
                raise bad(name, ">= 0")
        for name in ("frame_rate", "horizontal_resolution", "max_range", "sensor_height"):
            if not getattr(self, name) > 0:
                raise bad(name, "> 0")
        if self.n_frames < 1:
            raise bad("n_frames", ">= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise bad("dropout", "in [0, 1)")
        if not 0.0 <= self.parked_fraction <= 1.0:
            raise bad("parked_fraction", "in [0, 1]")
        if self.bumps >= 0.5 * self.sensor_height:
            raise bad("bumps", "below half the sensor height")
        if abs(self.slope) > 0.2:
            raise bad("slope", "within +-0.2")
        if self.horizontal_resolution > 5.0:
            raise bad("horizontal_resolution", "at most 5 degrees")
        if not 2 <= self.beams <= 256:
            raise bad("beams", "between 2 and 256")
        if not -90.0 < self.elevation_bottom < self.elevation_top < 90.0:
            raise bad("elevation_top", f"above elevation_bottom ({self.elevation_bottom!r}), both within +-90 degrees")
        return self


_NUMBER = (int, float, np.integer, np.floating)
_COUNTS = ("n_cars", "n_vans", "n_trucks", "n_pedestrians", "n_cyclists", "n_walls", "n_poles",
           "clutter", "min_label_points")
FIELDS = frozenset(f.name for f in dataclasses.fields(SyntheticConfig))


def make_config(base: SyntheticConfig | None = None, **changes) -> SyntheticConfig:
    """``base`` (or the defaults) with ``changes`` applied, validated."""
    unknown = sorted(set(changes) - FIELDS)
    if unknown:
        raise InputError(f"synthetic config: unknown field(s) {', '.join(unknown)}")
    cfg = dataclasses.replace(base or SyntheticConfig(), **changes)
    return cfg.validate()
