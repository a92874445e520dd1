"""The segmenter model file: weights plus everything needed to trust them.

A file holds a format tag and version, the class list, the architecture, the feature
normalisation it was trained with, the loss and Algorithm 1 parameters, and the training command
and data. Loading checks all of that against this code and raises ``ModelError`` with the reason
(missing, not a model, wrong version, features that no longer match): a silently mismatched model
would label points wrongly without any error.
"""

from __future__ import annotations

import hashlib
import io
import os

import torch

from sane.errors import ModelError
from sane.segmentation.base import CLASS_NAMES, MODELS_DIR, default_model_path  # noqa: F401 - re-exported
from sane.segmentation.features import FEATURE_NAMES, NORMALISATION, ROWS
from sane.segmentation.network import RangeUNet

FORMAT = "sane-segmenter"
FORMAT_VERSION = 1
CLASSES = [CLASS_NAMES[i] for i in sorted(CLASS_NAMES)]


def model_bytes(net: RangeUNet, *, cols: int, loss: str, params: dict | None, meta: dict,
                fg_threshold: float | None = None, class_threshold: float | None = None) -> bytes:
    """The model file's bytes. They depend only on the arguments (torch writes no time stamps),
    so a deterministic training run gives the same file, and the same ``file_version``."""
    payload = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "classes": list(CLASSES),
        "arch": {"name": "range-unet", "widths": list(net.widths), "in_ch": len(FEATURE_NAMES),
                 "point_hidden": net.point_head[0].out_features, "rows": ROWS, "cols": int(cols)},
        "features": {"names": list(FEATURE_NAMES), "normalisation": NORMALISATION},
        "loss": loss,
        "params": dict(params or {}),
        "meta": dict(meta),
        "inference": {"fg_threshold": None if fg_threshold is None else float(fg_threshold),
                      "class_threshold": None if class_threshold is None else float(class_threshold)},
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def write_atomic(path, data: bytes) -> None:
    """Write ``data`` to a temporary file renamed over ``path``: a reader never sees half a file."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def save_model(path, net: RangeUNet, *, cols: int, loss: str, params: dict | None, meta: dict,
               fg_threshold: float | None = None, class_threshold: float | None = None) -> None:
    """Write the model file atomically (a temporary file renamed over ``path``)."""
    write_atomic(path, model_bytes(net, cols=cols, loss=loss, params=params, meta=meta,
                                   fg_threshold=fg_threshold, class_threshold=class_threshold))


def file_version(path_or_bytes) -> str:
    """sha256 hex of a model file's bytes (given the bytes or a path): the model's version."""
    if isinstance(path_or_bytes, bytes | bytearray | memoryview):
        data = bytes(path_or_bytes)
    else:
        path = os.fspath(path_or_bytes)
        try:
            with open(path, "rb") as fh:
                data = fh.read()
        except OSError as exc:
            raise ModelError(f"{path}: cannot read the model file ({exc.strerror or exc})") from None
    return hashlib.sha256(data).hexdigest()


def load_model(path) -> tuple[RangeUNet, dict]:
    """(network in eval mode, the file's header without the weights); ModelError when unusable."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ModelError(f"{path}: segmenter model file not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a corrupt or foreign file
        raise ModelError(f"{path}: not a readable segmenter model file ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ModelError(f"{path}: not a SAnE segmenter model file")
    version = payload.get("version")
    if version != FORMAT_VERSION:
        raise ModelError(
            f"{path}: model format version {version!r}, this code reads version {FORMAT_VERSION}; "
            "retrain it with python -m sane.segmentation.train")
    if payload.get("classes") != CLASSES:
        raise ModelError(f"{path}: model classes {payload.get('classes')} differ from {CLASSES}")
    feats = payload.get("features", {})
    if feats.get("names") != list(FEATURE_NAMES) or feats.get("normalisation") != NORMALISATION:
        raise ModelError(f"{path}: model was trained with other input features than this code computes")
    arch = payload.get("arch", {})
    try:
        if arch.get("name") != "range-unet" or arch.get("rows") != ROWS:
            raise ValueError(f"unknown architecture {arch}")
        net = RangeUNet(in_ch=int(arch["in_ch"]), widths=tuple(arch["widths"]),
                        n_classes=len(CLASSES), point_hidden=int(arch["point_hidden"]))
        net.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelError(f"{path}: model weights do not fit the network ({exc})") from None
    net.eval()
    header = {k: v for k, v in payload.items() if k != "state_dict"}
    return net, header
