"""The hybrid segmenter: a learned model's classes where it is sure, the geometric foreground elsewhere.

A learned model tells a car from a wall or a bush, which the geometric segmenter cannot; but it
misses objects it is unsure of and sparse far ones, which one-click needs (a missed object cannot
be clicked). So the learned answer stands where the model is confident (``confident``: its
confidence in what it says); where it is unsure, or beyond ``far`` metres, the geometric
foreground counts, as UNKNOWN_FOREGROUND (one-click then judges the cluster by its shape). Beyond
``far`` a confident learned foreground keeps its class. The ground is the geometric one.

``get_segmenter("hybrid", model=path, loss="denoise")`` builds the learned part from a model
file (the shipped one of ``loss`` without ``model``). This module does not import torch: the
learned part does, when it is built.
"""

from __future__ import annotations

import time

import numpy as np

from sane.errors import InputError
from sane.segmentation.base import (
    BACKGROUND,
    UNKNOWN_FOREGROUND,
    SegmentationResult,
    get_segmenter,
    register_segmenter,
)

HYBRID_VERSION = "1"


class HybridSegmenter:
    """Combines a learned and a geometric segmenter point by point (see the module docstring)."""

    name = "hybrid"

    def __init__(self, learned, geometric=None, confident: float = 0.8, far: float = 30.0):
        if not 0.0 <= float(confident) <= 1.0:
            raise InputError(f"confident must be in [0, 1], got {confident}")
        if not float(far) > 0.0:
            raise InputError(f"far must be a positive distance in metres, got {far}")
        self.learned = learned
        self.geometric = geometric if geometric is not None else get_segmenter("geometric")
        self.confident = float(confident)
        self.far = float(far)
        self.path = getattr(learned, "path", None)
        self.version = (f"hybrid-{HYBRID_VERSION}({learned.version}+{self.geometric.version},"
                        f"c{self.confident:g},far{self.far:g})")

    def segment(self, points: np.ndarray) -> SegmentationResult:
        t0 = time.perf_counter()
        p = np.asarray(points)
        if p.ndim != 2 or p.shape[1] < 3:
            raise InputError(f"points must have shape (N, >=3), got {p.shape}")
        lr = self.learned.segment(p)
        gr = self.geometric.segment(p)
        with np.errstate(invalid="ignore"):
            near = np.hypot(p[:, 0], p[:, 1]) <= self.far  # NaN compares False: geometric decides
        sure = lr.confidence >= self.confident
        take_learned = sure & (near | (lr.class_ids != BACKGROUND))
        geo_ids = np.where(gr.foreground, UNKNOWN_FOREGROUND, BACKGROUND)
        class_ids = np.where(take_learned, lr.class_ids, geo_ids).astype(np.int8)
        confidence = np.where(take_learned, lr.confidence, gr.confidence).astype(np.float32)
        info = {"segmenter": self.name, "version": self.version, "confident": self.confident, "far": self.far,
                "learned_points": int(take_learned.sum()),
                "geometric_foreground_added": int(np.sum(~take_learned & gr.foreground)),
                "ms": (time.perf_counter() - t0) * 1000.0}
        return SegmentationResult(class_ids, confidence, gr.ground, info)


def _make(model=None, loss: str = "denoise", confident: float = 0.8, far: float = 30.0, geometric=None,
          **learned_kwargs) -> HybridSegmenter:
    """``get_segmenter("hybrid", ...)``: the learned part from ``model`` (a file) with ``loss``."""
    if loss not in ("ce", "denoise"):
        raise InputError(f"the hybrid segmenter's loss must be ce or denoise, got {loss!r}")
    kwargs = dict(learned_kwargs)
    if model is not None:
        kwargs["model"] = model
    learned = get_segmenter(loss, **kwargs)
    return HybridSegmenter(learned, geometric, confident=confident, far=far)


register_segmenter("hybrid", _make)
