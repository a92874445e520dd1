"""Compact web payload of a frame's points: what the browser downloads instead of the raw cloud.

Layout (little-endian), then gzip-compressed as a whole:
    magic  b"SANEPTS1"            8 bytes
    header uint32 N, float32 scale (metres per step), float32 origin x, y, z
    xyz    int16 (N, 3)           round((p - origin) / scale), clipped to the int16 range
    inten  uint8 (N,)             intensity in [0, 1] scaled to 0..255
Positions keep 5 mm steps over +-163 m around the origin (the sensor), far beyond LiDAR range;
a 120k-point KITTI frame is about 0.6 MB. Points outside the range are dropped and counted, so the
browser never draws a clipped point at a wrong place.
"""

from __future__ import annotations

import gzip
import struct

import numpy as np

from sane.errors import InputError

MAGIC = b"SANEPTS1"
HEADER = struct.Struct("<8sI4f")
DEFAULT_SCALE = 0.005
_LIMIT = 32767


def encode_payload(points: np.ndarray, scale: float = DEFAULT_SCALE, origin=(0.0, 0.0, 0.0),
                   level: int = 6) -> tuple[bytes, dict]:
    """Encode (N, 4) points; returns the gzip bytes and facts (kept, dropped, bytes, scale)."""
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] < 4:
        raise InputError(f"points must have shape (N, >=4), got {pts.shape}")
    origin = np.asarray(origin, dtype=np.float64).reshape(3)
    q = np.rint((pts[:, :3].astype(np.float64) - origin) / scale)
    keep = np.all(np.abs(q) <= _LIMIT, axis=1) & np.all(np.isfinite(q), axis=1)
    q = q[keep].astype("<i2")
    inten = np.clip(np.rint(pts[keep, 3].astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    n = int(q.shape[0])
    raw = HEADER.pack(MAGIC, n, scale, *origin) + q.tobytes() + inten.tobytes()
    blob = gzip.compress(raw, compresslevel=level, mtime=0)
    return blob, {"points": n, "dropped": int((~keep).sum()), "bytes": len(blob), "scale": scale}


def decode_payload(blob: bytes) -> np.ndarray:
    """Inverse of ``encode_payload``: (N, 4) float32 points (positions within scale / 2)."""
    try:
        raw = gzip.decompress(blob)
    except (OSError, EOFError) as exc:
        raise InputError(f"payload is not gzip data ({exc})") from None
    if len(raw) < HEADER.size:
        raise InputError("payload header is truncated")
    magic, n, scale, ox, oy, oz = HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise InputError(f"payload magic is {magic!r}, expected {MAGIC!r}")
    expected = HEADER.size + n * 7
    if len(raw) != expected:
        raise InputError(f"payload holds {len(raw)} bytes, expected {expected} for {n} points")
    q = np.frombuffer(raw, dtype="<i2", count=n * 3, offset=HEADER.size).reshape(n, 3)
    inten = np.frombuffer(raw, dtype=np.uint8, count=n, offset=HEADER.size + n * 6)
    out = np.empty((n, 4), dtype=np.float32)
    out[:, :3] = q.astype(np.float64) * scale + np.array([ox, oy, oz])
    out[:, 3] = inten / 255.0
    return out
