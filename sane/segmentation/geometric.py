"""The geometric segmenter: ground removal with a height map, no learning, no classes.

It is the baseline the learned segmenters are compared against, and the default behind one-click
when no model is deployed. Everything more than ``ground_tol`` above the local ground and below
``max_height`` is foreground of unknown class; the rest (road, pavement, tree crowns, facades high
up) is background. Points that are not finite are background.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sane.errors import InputError
from sane.ground import GroundParams, estimate_ground
from sane.segmentation.base import (
    BACKGROUND,
    UNKNOWN_FOREGROUND,
    SegmentationResult,
    register_segmenter,
)


@dataclass
class GeometricSegmenter:
    """Height-above-ground thresholding on a per-frame ground height map."""

    ground_tol: float = 0.2  # metres above the ground still counted as ground (curbs, grass)
    max_height: float = 4.2  # metres above the ground: taller than a truck; crowns and eaves go
    ground_params: GroundParams = field(default_factory=GroundParams)
    name: str = "geometric"
    version: str = "geometric-1"

    def segment(self, points: np.ndarray) -> SegmentationResult:
        p = np.asarray(points)
        if p.ndim != 2 or p.shape[1] < 3:
            raise InputError(f"points must have shape (N, >=3), got {p.shape}")
        t0 = time.perf_counter()
        ground = estimate_ground(p, self.ground_params)
        finite = np.all(np.isfinite(p[:, :3]), axis=1)
        height = np.full(p.shape[0], -np.inf)
        height[finite] = ground.height_above(p[finite, :3])
        fg = (height >= self.ground_tol) & (height <= self.max_height)
        class_ids = np.where(fg, UNKNOWN_FOREGROUND, BACKGROUND).astype(np.int8)
        # confidence: how far the point is from the ground threshold, saturating at 20 cm
        margin = np.where(np.isfinite(height), np.abs(height - self.ground_tol), 1.0)
        confidence = (0.5 + 0.5 * np.clip(margin / 0.2, 0.0, 1.0)).astype(np.float32)
        info = {
            "segmenter": self.name,
            "version": self.version,
            "ms": (time.perf_counter() - t0) * 1000.0,
            "foreground": int(fg.sum()),
        }
        return SegmentationResult(class_ids, confidence, ground, info)


register_segmenter("geometric", GeometricSegmenter)
