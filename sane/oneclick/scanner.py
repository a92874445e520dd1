"""The scanner's ring spacing, read from a frame's own points: now ``sane.sensor.rings`` (with the
beam count and the ring ladder of a scene's ``SensorProfile``); kept here for older imports."""

from __future__ import annotations

from sane.sensor.rings import ring_spacing

__all__ = ["ring_spacing"]
