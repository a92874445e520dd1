"""The Segmenter interface every per-point classifier implements (geometric, ce, denoise).

One-click, proposals and benchmarks take any Segmenter, so the learned models and the geometric
baseline are swapped by name.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sane.errors import InputError, ModelError
from sane.scene import CYCLIST_CLASSES, PEDESTRIAN_CLASSES, VEHICLE_CLASSES

BACKGROUND, VEHICLE, PEDESTRIAN, CYCLIST = 0, 1, 2, 3
UNKNOWN_FOREGROUND = -1  # foreground whose class the segmenter does not tell (geometric)
CLASS_NAMES = {BACKGROUND: "background", VEHICLE: "vehicle", PEDESTRIAN: "pedestrian", CYCLIST: "cyclist"}


def class_id_for(kitti_class: str) -> int:
    """Segmentation class of a KITTI object class (Misc, DontCare and unknown -> background)."""
    if kitti_class in VEHICLE_CLASSES:
        return VEHICLE
    if kitti_class in PEDESTRIAN_CLASSES:
        return PEDESTRIAN
    if kitti_class in CYCLIST_CLASSES:
        return CYCLIST
    return BACKGROUND


@dataclass
class SegmentationResult:
    """Per-point output for all N points of a frame."""

    class_ids: np.ndarray  # (N,) int8: BACKGROUND, VEHICLE, PEDESTRIAN, CYCLIST or UNKNOWN_FOREGROUND
    confidence: np.ndarray  # (N,) float32 in [0, 1], confidence of class_ids
    ground: Any = None  # the ground model when the segmenter builds one (see sane.ground)
    info: dict = field(default_factory=dict)

    @property
    def foreground(self) -> np.ndarray:
        return self.class_ids != BACKGROUND


class Segmenter(Protocol):
    name: str
    version: str

    def segment(self, points: np.ndarray) -> SegmentationResult: ...


_REGISTRY: dict[str, Callable[..., Segmenter]] = {}


def register_segmenter(name: str, factory: Callable[..., Segmenter]) -> None:
    _REGISTRY[name] = factory


def get_segmenter(name: str, **kwargs) -> Segmenter:
    """Build a segmenter by name; the learned ones import torch only here, on demand."""
    if name not in _REGISTRY:
        # modules register themselves on import; import lazily so torch loads only when asked
        module = {"geometric": "sane.segmentation.geometric", "ce": "sane.segmentation.learned",
                  "denoise": "sane.segmentation.learned", "hybrid": "sane.segmentation.hybrid"}.get(name)
        if module:
            importlib.import_module(module)
    if name not in _REGISTRY:
        raise InputError(f"unknown segmenter {name!r}; known: {sorted(_REGISTRY) or ['geometric', 'ce', 'denoise']}")
    return _REGISTRY[name](**kwargs)


# The segmenter the platform uses by default: whichever measures best for one-click on the real
# KITTI samples (``python -m sane.bench segmentation``; figures in the README).
DEFAULT_SEGMENTER = "geometric"


def default_segmenter_name() -> str:
    return DEFAULT_SEGMENTER


MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
LEARNED_SEGMENTERS = ("ce", "denoise")  # each has a shipped model file in MODELS_DIR


def default_model_path(loss: str) -> Path:
    """The shipped model of a loss ('ce' or 'denoise')."""
    return MODELS_DIR / f"segmenter-{loss}.pt"


def segmenter_version(name: str) -> str:
    """A segmenter's version without building it: a learned one is named by its model file's bytes,
    so a web process that only needs the version (to key a precompute) never imports torch."""
    if name not in LEARNED_SEGMENTERS:
        return get_segmenter(name).version
    path = default_model_path(name)
    try:
        digest = hashlib.sha1(path.read_bytes()).hexdigest()[:12]
    except OSError as exc:
        raise ModelError(f"cannot read the {name} model file {path}: {exc}") from exc
    return f"{name}-{digest}"
