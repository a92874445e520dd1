"""Who the simulated annotator is: how well they see a box, how precisely they drag, how fast they are.

The values are assumptions written down with their reasons, fixed before any benchmark ran (they
are not fitted to the paper's numbers, which come from people, a different tool and other frames):

- **Perception.** The "seen" box is the reference plus Gaussian noise. Position noise grows with
  range because a LiDAR's point spacing does: a 0.17 degree column step (KITTI's HDL-64E at 10 Hz)
  is 0.003 m per metre of range, and a person cannot place an edge better than the points show
  (the far side of an object is not seen at all). ``pos_sigma(r) = pos_base + pos_per_m * r``;
  sizes likewise (``size_base + size_per_m * r``). Heading noise follows from placing the two ends
  of the long side each with that position noise: ``atan(sqrt(2) * pos_sigma / length)``, so a
  pedestrian's heading is far less certain than a car's.
- **Drag precision.** A drag ends within a few pixels of where it was aimed; at the zoom of an
  object view (about 1-2 cm a pixel) that is a few centimetres (``drag_sigma``). Turning by the
  round handle errs by the same distance at the handle's radius. Key nudges are exact (5 cm, 1°).
- **Speed.** The KLM values (``sane.effort.costs``) describe practised users: ``skilled`` = 1.
  ``crowd`` = 42.10 / 29.00 = 1.45, the paper's ratio of crowd to skilled time per object with the
  same baseline tool (Table 2 baseline 42.10 s; skilled baseline 29.00 s).
- **Crowd noise.** Crowd workers see less carefully and zoom less (the paper's crowd baseline ends
  at 62 % mean IoU): their position and size noise is three times the skilled base and twice the
  per-metre growth; their drags land twice as far off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.errors import InputError


@dataclass(frozen=True)
class Profile:
    """One kind of annotator. Lengths in metres, ``time_factor`` multiplies every action's time."""

    name: str
    pos_base: float  # position noise at range 0 (m)
    pos_per_m: float  # growth of the position noise per metre of range
    size_base: float  # size noise (length, width, height) at range 0 (m)
    size_per_m: float
    drag_sigma: float  # where a drag ends, std per axis (m)
    time_factor: float

    def pos_sigma(self, rng_m) -> np.ndarray:
        return self.pos_base + self.pos_per_m * np.asarray(rng_m, dtype=np.float64)

    def size_sigma(self, rng_m) -> np.ndarray:
        return self.size_base + self.size_per_m * np.asarray(rng_m, dtype=np.float64)

    def yaw_sigma(self, rng_m, length) -> np.ndarray:
        """Heading noise (rad): both ends of the long side placed with the position noise."""
        lg = np.maximum(np.asarray(length, dtype=np.float64), 0.1)
        return np.arctan(np.sqrt(2.0) * self.pos_sigma(rng_m) / lg)


PROFILES = {
    "skilled": Profile("skilled", pos_base=0.05, pos_per_m=0.003, size_base=0.05, size_per_m=0.003,
                       drag_sigma=0.04, time_factor=1.0),
    "crowd": Profile("crowd", pos_base=0.15, pos_per_m=0.006, size_base=0.15, size_per_m=0.006,
                     drag_sigma=0.08, time_factor=42.10 / 29.00),
}


def get_profile(profile) -> Profile:
    """A Profile, or the one named (InputError for an unknown name)."""
    if isinstance(profile, Profile):
        return profile
    try:
        return PROFILES[profile]
    except (KeyError, TypeError):
        raise InputError(f"unknown annotator profile {profile!r}; expected one of {', '.join(PROFILES)}") from None
