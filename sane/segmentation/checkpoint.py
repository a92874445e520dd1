"""Training checkpoints: everything a run needs to go on exactly where it stopped.

A training job can die at any moment (a lost worker, a deploy, a kill -9). Resuming from the last
checkpoint must give the very weights an uninterrupted run gives, or a resumed run could not be
trusted (or compared) at all; so a checkpoint holds every piece of state the loop reads: the
network (its BatchNorm statistics included), the optimiser's moments and step counts, the step
counter (which is the learning-rate schedule's position), the elapsed time (for a time budget),
the loss history, and the numpy and torch random generators' states. It also holds the run's
identity -- its settings and a fingerprint of its data -- and refuses to resume a different run:
continuing 500 steps of one spec with another gives a model that belongs to neither.

A checkpoint is one ``torch.save`` blob (bytes): tensors as tensors, the rest as a JSON string
(the generators' 128-bit states are plain JSON integers there). Loading uses ``weights_only``.
"""

from __future__ import annotations

import hashlib
import io
import json

import numpy as np
import torch

from sane.errors import InputError

FORMAT = "sane-training-checkpoint"
FORMAT_VERSION = 1


def data_fingerprint(real, synth, all_around) -> str:
    """sha256 over the training samples' names and point counts (and how each is cropped):
    the same frames give the same fingerprint without hashing millions of points."""
    items = {"real": [[s.name, int(s.points.shape[0]), bool(a)] for s, a in zip(real, all_around, strict=True)],
             "synthetic": [[s.name, int(s.points.shape[0])] for s in synth]}
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()


def _to_cpu(obj):
    """A copy with CPU tensors and plain Python numbers (the schedule sets numpy floats as lr,
    which ``weights_only`` loading refuses)."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().clone()
    if isinstance(obj, dict):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_to_cpu(v) for v in obj)
    return obj


def _normal(obj):
    """JSON's view of a value (tuples become lists), so identities compare as they are stored."""
    return json.loads(json.dumps(obj))


def pack(*, net, opt, rng: np.random.Generator, step: int, history: list, elapsed: float,
         identity: dict, device: str = "cpu") -> bytes:
    """A checkpoint blob of the loop's whole state (tensors are stored on the CPU)."""
    state = {"step": int(step), "history": [float(h) for h in history], "elapsed": float(elapsed),
             "numpy_rng": rng.bit_generator.state, "identity": _normal(identity)}
    payload = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "state": json.dumps(state),
        "net": _to_cpu(net.state_dict()),
        "optimizer": _to_cpu(opt.state_dict()),
        "torch_rng": torch.get_rng_state(),
        "cuda_rng": torch.cuda.get_rng_state() if str(device).startswith("cuda") else None,
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def read(blob: bytes) -> dict:
    """The checkpoint's payload with its state decoded; InputError when it is not one."""
    try:
        payload = torch.load(io.BytesIO(bytes(blob)), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a corrupt or foreign blob
        raise InputError(f"not a readable training checkpoint ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError("not a SAnE training checkpoint")
    if payload.get("version") != FORMAT_VERSION:
        raise InputError(f"training checkpoint version {payload.get('version')!r}, this code reads "
                         f"version {FORMAT_VERSION}; start the run again without it")
    payload["state"] = json.loads(payload["state"])
    return payload


def differences(here, there, prefix: str = "") -> list[str]:
    """Human-readable differences between two JSON-like values (this run's and the checkpoint's)."""
    if isinstance(here, dict) and isinstance(there, dict):
        out = []
        for k in sorted(set(here) | set(there), key=str):
            out += differences(here.get(k), there.get(k), f"{prefix}{k}.")
        return out
    if here != there:
        return [f"{prefix[:-1] or 'value'}: {here!r} here, {there!r} in the checkpoint"]
    return []


def check_identity(payload: dict, identity: dict) -> None:
    """Refuse a checkpoint of another run: other data, or other settings (named)."""
    here, there = _normal(identity), payload["state"]["identity"]
    if here.get("data") != there.get("data"):
        raise InputError("the training checkpoint was made on other data (frame names or point "
                         "counts differ); start the run again without it")
    diff = differences(here, there)
    if diff:
        raise InputError("the training checkpoint was made with other settings (" + "; ".join(diff[:5])
                         + ("; ..." if len(diff) > 5 else "") + "); start the run again without it")


def restore(blob: bytes, *, identity: dict, net, opt, rng: np.random.Generator,
            device: str = "cpu") -> tuple[int, list[float], float]:
    """Load a checkpoint into ``net``, ``opt`` and ``rng`` (and torch's generators) after checking
    it belongs to this run; returns (step, loss history, elapsed seconds)."""
    payload = read(blob)
    check_identity(payload, identity)
    state = payload["state"]
    try:
        net.load_state_dict(payload["net"])
        opt.load_state_dict(payload["optimizer"])
    except (KeyError, ValueError, RuntimeError) as exc:
        raise InputError(f"the training checkpoint does not fit this network ({exc})") from None
    rng.bit_generator.state = state["numpy_rng"]
    torch.set_rng_state(payload["torch_rng"])
    if payload.get("cuda_rng") is not None and str(device).startswith("cuda"):
        torch.cuda.set_rng_state(payload["cuda_rng"])
    return int(state["step"]), [float(h) for h in state["history"]], float(state["elapsed"])
