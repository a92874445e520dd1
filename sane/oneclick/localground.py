"""The ground under one clicked object, kept from riding up on the object's own underside.

The frame's height map takes the lowest returns per cell as the road. Around a far vehicle the
road behind and under it is hidden, and the lowest returns of some cells are the vehicle's own
sills and bumpers: the map then runs up to 0.7 m above the road under it. Everything one-click
measures from the ground goes wrong with it: the line-of-sight probes at 0.5 and 0.8 m "above the
road" float past the body into the windows and see through them (so the box does not grow where
the vehicle is), the top looks low (a van is taken for a car) and the bottom high. The road is
still seen somewhere around the vehicle: the map is capped at a little above its low envelope in
a disc around the cluster.
"""

from __future__ import annotations

import numpy as np

from sane.ground import GroundModel
from sane.oneclick.params import OneClickParams

DISC_STEP = 0.5  # metres between the samples of the map in the disc (the map's own cell)


class CappedGround(GroundModel):
    """``base`` capped at ``cap``: height_at = min(base, cap)."""

    def __init__(self, base: GroundModel, cap: float):
        super().__init__(base.origin, base.cell, base.heights, base.observed, dict(base.info))
        self.base = base
        self.cap = float(cap)

    def height_at(self, xy) -> np.ndarray:
        return np.minimum(self.base.height_at(xy), self.cap)


def local_ground(ground: GroundModel, xyz: np.ndarray, params: OneClickParams) -> GroundModel:
    """``ground`` capped near the cluster ``xyz`` (n, 3) at ``params.ground_cap_above`` over the
    map's low envelope (``ground_floor_quantile``) within ``ground_disc`` of the cluster's
    footprint; ``ground`` itself when the map nowhere rides that high there."""
    if xyz.shape[0] == 0 or params.ground_disc <= 0:
        return ground
    lo, hi = xyz[:, :2].min(axis=0), xyz[:, :2].max(axis=0)
    r = params.ground_disc
    gx = np.arange(lo[0] - r, hi[0] + r + 1e-9, DISC_STEP)
    gy = np.arange(lo[1] - r, hi[1] + r + 1e-9, DISC_STEP)
    grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    g = ground.height_at(grid)
    floor = float(np.percentile(g, params.ground_floor_quantile))
    cap = floor + params.ground_cap_above
    under = ground.height_at(xyz[:, :2])
    if not np.any(under > cap):
        return ground
    return CappedGround(ground, cap)
