"""The learned segmenters ``ce`` and ``denoise``: the range-image network behind the Segmenter
interface. Both are the same network; they differ only in the loss they were trained with (plain
cross-entropy or Algorithm 1's weighted one), which is the paper's ablation.

Importing this module registers both names; each loads its shipped model from ``sane/models``
unless given another file (``get_segmenter("denoise", model="path.pt")``).

A point is foreground when its background probability is below ``fg_threshold`` (stored in the
model file, overridable per segmenter), and then takes its most likely object class. A threshold
above 0.5 trades precision for recall: one-click's region growing shrugs off a few extra points
but loses an object whose points are missing. With no threshold the plain argmax decides.

A foreground point whose class is uncertain (its class probability given foreground below
``class_threshold``) is reported as UNKNOWN_FOREGROUND rather than a guess: one-click fits a box
with the size prior of the cluster's class, and a wrong class (a cyclist called a car) costs more
than none, where one-click falls back to judging the cluster's shape.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from sane.errors import InputError
from sane.segmentation.base import UNKNOWN_FOREGROUND, SegmentationResult, register_segmenter
from sane.segmentation.dataset import encode
from sane.segmentation.modelfile import default_model_path, load_model


class LearnedSegmenter:
    """Per-point classes and confidences for all N points of a frame, on the CPU."""

    def __init__(self, model=None, name: str | None = None, loss: str = "denoise",
                 fg_threshold: float | None = None, class_threshold: float | None = None):
        path = model if model is not None else default_model_path(loss)
        self.net, self.header = load_model(path)
        if fg_threshold is None:
            fg_threshold = self.header.get("inference", {}).get("fg_threshold")
        if fg_threshold is not None and not 0.0 < float(fg_threshold) <= 1.0:
            raise InputError(f"fg_threshold must be in (0, 1], got {fg_threshold}")
        self.fg_threshold = None if fg_threshold is None else float(fg_threshold)
        if class_threshold is None:
            class_threshold = self.header.get("inference", {}).get("class_threshold")
        self.class_threshold = None if class_threshold is None else float(class_threshold)
        self.path = str(path)
        self.name = name or self.header.get("loss", loss)
        self.cols = int(self.header["arch"]["cols"])
        meta = self.header.get("meta", {})
        self.version = f"{self.name}-v{self.header['version']}-{meta.get('id', 'unknown')}"

    def logits(self, points: np.ndarray) -> np.ndarray:
        """(N, 4) raw class scores."""
        enc = encode(points, self.cols)
        n = enc.pixel.shape[0]
        with torch.inference_mode():
            out = self.net(torch.from_numpy(enc.image[None]), torch.zeros(n, dtype=torch.long),
                           torch.from_numpy(enc.pixel), torch.from_numpy(enc.feats),
                           torch.from_numpy(enc.behind))
        return out.numpy()

    def segment(self, points: np.ndarray) -> SegmentationResult:
        t0 = time.perf_counter()
        p = np.asarray(points)
        if p.ndim != 2 or p.shape[1] < 3:
            raise InputError(f"points must have shape (N, >=3), got {p.shape}")
        pts = np.zeros((p.shape[0], 4), dtype=np.float32)
        pts[:, : min(4, p.shape[1])] = p[:, :4]
        finite = np.all(np.isfinite(pts), axis=1)
        class_ids = np.zeros(pts.shape[0], dtype=np.int8)
        confidence = np.zeros(pts.shape[0], dtype=np.float32)
        if finite.any():
            z = self.logits(pts[finite])
            z = z - z.max(axis=1, keepdims=True)
            prob = np.exp(z)
            prob /= prob.sum(axis=1, keepdims=True)
            cid = prob.argmax(axis=1)
            if self.fg_threshold is not None:
                cid = np.where(prob[:, 0] < self.fg_threshold, prob[:, 1:].argmax(axis=1) + 1, 0)
            conf = prob[np.arange(cid.size), cid]
            cid = cid.astype(np.int8)
            if self.class_threshold is not None:
                given_fg = conf / np.maximum(1.0 - prob[:, 0], 1e-6)
                unsure = (cid > 0) & (given_fg < self.class_threshold)
                cid[unsure] = UNKNOWN_FOREGROUND
                conf = np.where(unsure, 1.0 - prob[:, 0], conf)
            class_ids[finite] = cid
            confidence[finite] = conf.astype(np.float32)
        info = {"segmenter": self.name, "version": self.version, "model": self.path,
                "fg_threshold": self.fg_threshold, "class_threshold": self.class_threshold,
                "ms": (time.perf_counter() - t0) * 1000.0}
        return SegmentationResult(class_ids, confidence, None, info)


def _factory(loss: str):
    def make(model=None, **kwargs):
        return LearnedSegmenter(model=model, name=loss, loss=loss, **kwargs)

    return make


register_segmenter("ce", _factory("ce"))
register_segmenter("denoise", _factory("denoise"))
