"""Who the simulated annotator is: how well they read points, how precisely they drag, how fast they are.

The values are assumptions written down with their reasons, fixed before any benchmark ran (they
are not fitted to the paper's numbers, which come from people, a different tool and other frames):

- **Perception** (``sane.effort.perception``): what the person believes comes from the object's
  points. ``edge_sigma`` is how far off they put an edge the points show, at the object view's zoom
  (about 1-2 cm a pixel: a couple of pixels); ``read_factor`` how much of the gap between two
  returns they misjudge on top of that (half of it for a practised reader: the surface lies
  somewhere in the gap). The unseen sides come from the class's usual size, so the error grows where
  the points are few or one-sided, whoever reads them.
- **Drag precision.** A drag ends within a few pixels of where it was aimed; at the zoom of an
  object view (about 1-2 cm a pixel) that is a few centimetres (``drag_sigma``). Turning by the
  round handle errs by the same distance at the handle's radius. Key nudges are exact (5 cm, 1°).
- **Speed.** The KLM values (``sane.effort.costs``) describe practised users: ``skilled`` = 1.
  ``crowd`` = 42.10 / 29.00 = 1.45, the paper's ratio of crowd to skilled time per object with the
  same baseline tool (Table 2 baseline 42.10 s; skilled baseline 29.00 s).
- **Crowd noise.** Crowd workers read less carefully and zoom less (the paper's crowd baseline ends
  at 62 % mean IoU): their edge error is three times the skilled one and they misjudge a whole gap
  between returns, twice the skilled share; their drags land twice as far off.
"""

from __future__ import annotations

from dataclasses import dataclass

from sane.errors import InputError


@dataclass(frozen=True)
class Profile:
    """One kind of annotator. Lengths in metres, ``time_factor`` multiplies every action's time."""

    name: str
    edge_sigma: float  # error placing an edge the points show, at the object view's zoom (m)
    read_factor: float  # share of the object's point spacing misjudged on top of it
    drag_sigma: float  # where a drag ends, std per axis (m)
    time_factor: float


PROFILES = {
    "skilled": Profile("skilled", edge_sigma=0.03, read_factor=0.5, drag_sigma=0.04, time_factor=1.0),
    "crowd": Profile("crowd", edge_sigma=0.09, read_factor=1.0, drag_sigma=0.08, time_factor=42.10 / 29.00),
}


def get_profile(profile) -> Profile:
    """A Profile, or the one named (InputError for an unknown name)."""
    if isinstance(profile, Profile):
        return profile
    try:
        return PROFILES[profile]
    except (KeyError, TypeError):
        raise InputError(f"unknown annotator profile {profile!r}; expected one of {', '.join(PROFILES)}") from None
