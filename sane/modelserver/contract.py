"""The model-server contract, version ``CONTRACT_VERSION`` (docs/model-server.md has the full text).

The lifecycle follows the Label Studio ML back end: ``GET /health``, ``POST /setup``, ``POST
/predict``. A predict request holds one or more tasks, each a frame: its points (inline bytes or a
URL), its pose and the scene's sensor profile. The answer holds one result per task, each a list of
regions ``{"type": "cuboid", "value": {"box": [x, y, z, l, w, h, yaw], "class": C, "score": S}}``
in the platform's box convention (LiDAR frame, geometric centre, yaw about +z from +x).

``parse_predict_response`` refuses a broken answer as a whole (``ContractError``, with the reason):
the wrong content type, not JSON, the wrong contract, a missing or extra result, a box of the wrong
shape, a NaN, a box larger than any object or beyond any LiDAR's range, a score outside [0, 1], a
class the server was not registered for. A refused answer gives nothing to store.
"""

from __future__ import annotations

import base64
import gzip
import json
import math
from dataclasses import dataclass

import numpy as np

from sane.boxes import wrap_yaw
from sane.errors import InputError
from sane.payload import decode_payload

CONTRACT_VERSION = "sane-detect/1"
# points formats: "float32" is gzip of little-endian float32 rows x, y, z, intensity (lossless, what
# the platform stores); "sanepts" is the browser payload (sane.payload, 5 mm steps, gzip already)
POINT_FORMATS = ("float32", "sanepts")
MAX_BOXES = 1000  # per frame
MAX_SIZE = 30.0  # metres: no side of an object's box is longer (a tram is ~ 30 m)
MIN_SIZE = 0.01  # metres
MAX_RANGE = 300.0  # metres from the sensor in x and y
MAX_HEIGHT = 60.0  # metres from the sensor in z
MAX_CLASS_CHARS = 50
MAX_RESPONSE_BYTES = 16 << 20  # what the client reads at most (a longer body is refused unread)


class ContractError(InputError):
    """A request or answer that breaks the contract; ``reason`` says how."""


@dataclass
class Prediction:
    """One frame's validated answer."""

    boxes: np.ndarray  # (K, 7) float64, yaw wrapped
    classes: list[str]
    scores: np.ndarray  # (K,) float64 in [0, 1]
    point_counts: np.ndarray  # (K,) int64, -1 where the server gave none
    model_version: str = ""


def encode_points(points: np.ndarray, fmt: str = "float32") -> dict:
    """The inline points object of a task: ``{"format", "encoding": "base64", "count", "data"}``."""
    pts = np.ascontiguousarray(np.asarray(points, dtype="<f4")[:, :4])
    if fmt == "float32":
        blob = gzip.compress(pts.tobytes(), compresslevel=1, mtime=0)
    elif fmt == "sanepts":
        from sane.payload import encode_payload

        blob, _ = encode_payload(pts)
    else:
        raise ContractError(f"unknown points format {fmt!r}; known: {list(POINT_FORMATS)}")
    return {"format": fmt, "encoding": "base64", "count": int(pts.shape[0]),
            "data": base64.b64encode(blob).decode("ascii")}


def decode_points(obj: dict, blob: bytes | None = None) -> np.ndarray:
    """(N, 4) float32 points of a task's points object; ``blob``: the bytes fetched from its ``url``."""
    if not isinstance(obj, dict):
        raise ContractError("points must be an object")
    fmt = obj.get("format", "float32")
    if fmt not in POINT_FORMATS:
        raise ContractError(f"unknown points format {fmt!r}; known: {list(POINT_FORMATS)}")
    if blob is None:
        data = obj.get("data")
        if not isinstance(data, str):
            raise ContractError("points need inline base64 'data' or a 'url'")
        try:
            blob = base64.b64decode(data, validate=True)
        except ValueError as exc:
            raise ContractError(f"points data is not base64: {exc}") from None
    if fmt == "sanepts":
        return decode_payload(blob)
    try:
        raw = gzip.decompress(blob)
    except (OSError, EOFError) as exc:
        raise ContractError(f"points data is not gzip: {exc}") from None
    if len(raw) % 16:
        raise ContractError(f"float32 points hold {len(raw)} bytes, not a multiple of 16")
    pts = np.frombuffer(raw, dtype="<f4").reshape(-1, 4).copy()
    count = obj.get("count")
    if count is not None and count != pts.shape[0]:
        raise ContractError(f"points hold {pts.shape[0]} rows, count says {count}")
    return pts


def build_predict_request(tasks: list[dict], classes=None, score_threshold: float = 0.0,
                          model_version: str = "") -> dict:
    """The body of ``POST /predict``. ``tasks``: ``[{"id", "data": {"points", "pose", "sensor",
    "timestamp", "frame"}}]`` (``points`` from ``encode_points`` or ``{"format", "url"}``)."""
    return {"contract": CONTRACT_VERSION, "model_version": model_version, "tasks": tasks,
            "params": {"classes": list(classes or []), "score_threshold": float(score_threshold)}}


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ContractError(f"{what} is {type(value).__name__}, not a number")
    out = float(value)
    if not math.isfinite(out):
        raise ContractError(f"{what} is {value!r}, not finite")
    return out


def check_content_type(content_type: str | None) -> None:
    main = (content_type or "").split(";")[0].strip().lower()
    if main != "application/json":
        raise ContractError(f"answer content type is {content_type or 'missing'!r}, not application/json")


def parse_json(body: bytes, content_type: str | None = "application/json") -> dict:
    check_content_type(content_type)
    if len(body) > MAX_RESPONSE_BYTES:
        raise ContractError(f"answer holds more than {MAX_RESPONSE_BYTES} bytes")
    try:
        obj = json.loads(body.decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ContractError(f"answer is not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ContractError("answer is not a JSON object")
    return obj


def _refuse_constant(name: str):
    raise ContractError(f"answer holds {name}, which JSON does not allow")


def parse_region(region, where: str, classes: set | None) -> tuple[np.ndarray, str, float, int]:
    if not isinstance(region, dict):
        raise ContractError(f"{where} is not an object")
    if region.get("type", "cuboid") != "cuboid":
        raise ContractError(f"{where} has type {region.get('type')!r}, not 'cuboid'")
    value = region.get("value")
    if not isinstance(value, dict):
        raise ContractError(f"{where} has no 'value' object")
    box = value.get("box")
    if not isinstance(box, list) or len(box) != 7:
        got = f"{len(box)} items" if isinstance(box, list) else repr(box)[:40]
        raise ContractError(f"{where} box must be a list of 7 numbers [x, y, z, l, w, h, yaw], got {got}")
    b = np.array([_number(v, f"{where} box[{i}]") for i, v in enumerate(box)], dtype=np.float64)
    if np.any(np.abs(b[:2]) > MAX_RANGE) or abs(b[2]) > MAX_HEIGHT:
        raise ContractError(f"{where} centre {b[:3].round(2).tolist()} lies beyond any LiDAR's range")
    if np.any(b[3:6] < MIN_SIZE) or np.any(b[3:6] > MAX_SIZE):
        raise ContractError(f"{where} size {b[3:6].round(3).tolist()} m is not an object's "
                            f"(each side {MIN_SIZE} to {MAX_SIZE} m)")
    b[6] = wrap_yaw(b[6])
    cls = value.get("class")
    if not isinstance(cls, str) or not cls.strip() or len(cls) > MAX_CLASS_CHARS:
        raise ContractError(f"{where} class must be a non-empty string of at most {MAX_CLASS_CHARS} characters")
    if classes and cls not in classes:
        raise ContractError(f"{where} class {cls!r} is not one the server was registered for: {sorted(classes)}")
    score = _number(value.get("score"), f"{where} score")
    if not 0.0 <= score <= 1.0:
        raise ContractError(f"{where} score {score} is outside [0, 1]")
    count = value.get("point_count")
    if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 0):
        raise ContractError(f"{where} point_count must be a non-negative integer")
    return b, cls, score, -1 if count is None else int(count)


def parse_predict_response(obj: dict, task_ids: list[str], classes=None, score_threshold: float = 0.0,
                           ) -> list[Prediction]:
    """The validated predictions, one per task in ``task_ids`` order; boxes scoring below
    ``score_threshold`` are left out (the registration's filter, not an error)."""
    contract = obj.get("contract", CONTRACT_VERSION)
    if contract != CONTRACT_VERSION:
        raise ContractError(f"answer follows contract {contract!r}, the platform speaks {CONTRACT_VERSION!r}")
    results = obj.get("results")
    if not isinstance(results, list):
        raise ContractError("answer has no 'results' list")
    if len(results) != len(task_ids):
        raise ContractError(f"answer holds {len(results)} results for {len(task_ids)} tasks")
    wanted = set(classes or [])
    out = []
    for n, (res, tid) in enumerate(zip(results, task_ids)):
        if not isinstance(res, dict):
            raise ContractError(f"result {n} is not an object")
        if "id" in res and str(res["id"]) != str(tid):
            raise ContractError(f"result {n} answers task {res['id']!r}, not {tid!r}")
        regions = res.get("result")
        if not isinstance(regions, list):
            raise ContractError(f"result {n} has no 'result' list")
        if len(regions) > MAX_BOXES:
            raise ContractError(f"result {n} holds {len(regions)} boxes, more than {MAX_BOXES}")
        parsed = [parse_region(r, f"result {n} region {k}", wanted) for k, r in enumerate(regions)]
        parsed = [p for p in parsed if p[2] >= score_threshold]
        version = res.get("model_version", obj.get("model_version", ""))
        out.append(Prediction(
            np.array([p[0] for p in parsed], dtype=np.float64).reshape(-1, 7), [p[1] for p in parsed],
            np.array([p[2] for p in parsed], dtype=np.float64), np.array([p[3] for p in parsed], dtype=np.int64),
            str(version or "")[:100]))
    return out


def regions(boxes, classes, scores, point_counts=None) -> list[dict]:
    """A server's side: one frame's boxes as the answer's regions."""
    out = []
    for i, (box, cls, score) in enumerate(zip(np.asarray(boxes).reshape(-1, 7), classes, scores)):
        value = {"box": [float(v) for v in box], "class": str(cls), "score": float(score)}
        if point_counts is not None:
            value["point_count"] = int(point_counts[i])
        out.append({"type": "cuboid", "from_name": "box", "to_name": "points", "value": value})
    return out
