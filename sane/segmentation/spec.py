"""The settings of one segmenter training run, checked once where they come in.

A ``TrainSpec`` travels as JSON (a training run's settings, a checkpoint, a model file's header),
so it converts to a plain dict and back; a dict from outside (an admin form, a command line) is
validated here and refused with a message naming the setting, rather than failing deep inside a
training job minutes later. Numbers are stored in one canonical type (floats stay floats, ints
ints), so the same settings always serialise to the same bytes: the model file's hash names it.

Importing this module does not import torch (the web process validates settings without it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from sane.errors import InputError
from sane.segmentation.weights import DEFAULT_PARAMS

LOSSES = ("ce", "denoise")
DEVICES = ("cpu", "cuda", "auto")


def _int(name: str, v, low: int) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"training setting {name} must be an integer, got {v!r}")
    if v < low:
        raise InputError(f"training setting {name} must be at least {low}, got {v}")
    return v


def _float(name: str, v, low: float, high: float = math.inf, open_low: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"training setting {name} must be a finite number, got {v!r}")
    v = float(v)
    if v < low or v > high or (open_low and v == low):
        lo = "(" if open_low else "["
        raise InputError(f"training setting {name} must be in {lo}{low:g}, {high:g}], got {v:g}")
    return v


def _params(v) -> dict:
    if not isinstance(v, Mapping):
        raise InputError(f"training setting params must be a dict of Algorithm 1 parameters, got {v!r}")
    unknown = sorted(set(v) - set(DEFAULT_PARAMS))
    if unknown:
        raise InputError(f"unknown Algorithm 1 parameter(s) {unknown}; known: {list(DEFAULT_PARAMS)}")
    merged = dict(DEFAULT_PARAMS, **v)
    return {k: _float(f"params.{k}", merged[k], -math.inf if k == "zO" else 0.0) for k in DEFAULT_PARAMS}


@dataclass(frozen=True)
class TrainSpec:
    """What a training run does; the defaults are the shipped models' settings."""

    loss: str = "denoise"
    steps: int = 1000
    seed: int = 0
    lr: float = 2e-3
    batch: int = 4
    real_fraction: float = 0.5  # share of batch items from the given frames when synthetic ones exist
    synthetic: int = 100  # synthetic frames added, generated from ``seed``
    class_balance: float = 0.5  # power of train.class_weights; 0 = off
    fg_threshold: float | None = 0.6  # stored in the model file (see learned.py)
    class_threshold: float | None = 0.9
    widths: tuple[int, ...] = (16, 32, 48, 64)
    params: dict = field(default_factory=lambda: dict(DEFAULT_PARAMS))  # Algorithm 1
    device: str = "cpu"  # cpu | cuda | auto (cuda when available)

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if self.loss not in LOSSES:
            raise InputError(f"training setting loss must be one of {list(LOSSES)}, got {self.loss!r}")
        if self.device not in DEVICES:
            raise InputError(f"training setting device must be one of {list(DEVICES)}, got {self.device!r}")
        put("steps", _int("steps", self.steps, 1))
        put("seed", _int("seed", self.seed, 0))
        put("batch", _int("batch", self.batch, 1))
        put("synthetic", _int("synthetic", self.synthetic, 0))
        put("lr", _float("lr", self.lr, 0.0, open_low=True))
        put("real_fraction", _float("real_fraction", self.real_fraction, 0.0, 1.0))
        put("class_balance", _float("class_balance", self.class_balance, 0.0))
        if self.fg_threshold is not None:
            put("fg_threshold", _float("fg_threshold", self.fg_threshold, 0.0, 1.0, open_low=True))
        if self.class_threshold is not None:
            put("class_threshold", _float("class_threshold", self.class_threshold, 0.0, 1.0))
        w = self.widths
        if isinstance(w, str | bytes) or not hasattr(w, "__len__") or len(w) != 4:
            raise InputError(f"training setting widths must be 4 channel counts, got {w!r}")
        put("widths", tuple(_int("widths", x, 1) for x in w))
        put("params", _params(self.params))

    def to_dict(self) -> dict:
        """Plain JSON-able settings (lists for tuples), in field order."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["widths"] = list(self.widths)
        out["params"] = dict(self.params)
        return out

    @classmethod
    def from_dict(cls, d: Mapping | None) -> TrainSpec:
        """Settings from a dict; missing keys take the defaults, unknown keys are refused."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise InputError(f"training settings must be a dict, got {type(d).__name__}")
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise InputError(f"unknown training setting(s) {unknown}; known: {known}")
        return cls(**d)


def resolve_device(device: str) -> str:
    """The torch device a setting means: "auto" is cuda when torch sees a GPU, else cpu; "cuda"
    without one is refused (a run asked for a GPU should not crawl along on the CPU unnoticed)."""
    if device not in DEVICES:
        raise InputError(f"device must be one of {list(DEVICES)}, got {device!r}")
    if device == "cpu":
        return "cpu"
    import torch  # only here: validating settings must not need torch

    if torch.cuda.is_available():
        return "cuda"
    if device == "cuda":
        raise InputError("device cuda was asked for but torch sees no CUDA GPU (use cpu or auto)")
    return "cpu"
