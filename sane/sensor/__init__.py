"""The scanner as its points show it: a scene's ``SensorProfile`` (``measure_profile``) and the rings
behind it (``ring_spacing``, ``ring_ladder``), so the assists read the scanner from the data."""

from sane.sensor.profile import PROFILE_VERSION, SensorProfile, measure_profile, pick_frames
from sane.sensor.rings import RingLadder, ring_ladder, ring_pattern, ring_spacing

__all__ = [
    "PROFILE_VERSION",
    "RingLadder",
    "SensorProfile",
    "measure_profile",
    "pick_frames",
    "ring_ladder",
    "ring_pattern",
    "ring_spacing",
]
