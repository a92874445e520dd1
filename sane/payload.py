"""Compact web payload of a frame's points: what the browser downloads instead of the raw cloud.

Layout (little-endian), then gzip-compressed as a whole:
    magic  b"SANEPTS2"            8 bytes
    header uint32 N, float32 scale (metres per step), float32 origin x, y, z
    xyz    per axis x, y, z: the low bytes (N), then the high bytes (N) of
           zigzag(q[i] - q[i-1]) (uint16, the difference wrapped to 16 bits; q[-1] = 0),
           q = round((p - origin) / scale) clipped to the int16 range
    inten  uint8 (N,)             intensity in [0, 1] scaled to 0..255
Positions keep 5 mm steps over +-163 m around the origin (the sensor), far beyond LiDAR range.
A scanner writes its points in scan order, so a point lies near the one before it: the differences
are small numbers whose high bytes are nearly all zero, and gzip packs them into about half the
bytes of the positions themselves (a 120k-point KITTI frame: 0.29 MB, 0.57 MB as plain int16; a
million points merged from eight sweeps: 2.3 MB). Points outside the range are dropped and counted,
so the browser never draws a clipped point at a wrong place.

``decode_payload`` (and the browser's ``static/common/payload.js``) also read the first layout,
``SANEPTS1`` (plain int16 xyz rows), which payloads stored before it still have.
"""

from __future__ import annotations

import gzip
import struct

import numpy as np

from sane.errors import InputError

MAGIC = b"SANEPTS2"
MAGIC_V1 = b"SANEPTS1"
HEADER = struct.Struct("<8sI4f")
DEFAULT_SCALE = 0.005
_LIMIT = 32767


def _zigzag_deltas(q: np.ndarray) -> np.ndarray:
    """(3, N) uint16 zigzag of each axis's difference to the point before it, wrapped to 16 bits."""
    d = np.diff(q.T.astype(np.int32), axis=1, prepend=0).astype(np.int16).astype(np.int32)
    return ((d << 1) ^ (d >> 15)).astype(np.uint16)


def _undo_deltas(z: np.ndarray) -> np.ndarray:
    """(N, 3) int16 positions from the (3, N) zigzag deltas."""
    zz = z.astype(np.int64)
    d = (zz >> 1) ^ -(zz & 1)
    q = np.cumsum(d, axis=1)
    return (((q + 32768) % 65536) - 32768).astype(np.int16).T


def encode_payload(points: np.ndarray, scale: float = DEFAULT_SCALE, origin=(0.0, 0.0, 0.0),
                   level: int = 6) -> tuple[bytes, dict]:
    """Encode (N, 4) points; returns the gzip bytes and facts (kept, dropped, bytes, scale)."""
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] < 4:
        raise InputError(f"points must have shape (N, >=4), got {pts.shape}")
    origin = np.asarray(origin, dtype=np.float64).reshape(3)
    q = np.rint((pts[:, :3].astype(np.float64) - origin) / scale)
    keep = np.all(np.abs(q) <= _LIMIT, axis=1) & np.all(np.isfinite(q), axis=1)
    q = q[keep].astype(np.int16)
    inten = np.clip(np.rint(pts[keep, 3].astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    n = int(q.shape[0])
    z = _zigzag_deltas(q)
    planes = np.stack([z & 0xFF, z >> 8], axis=1).astype(np.uint8)  # (3, 2, N): low bytes, high bytes
    raw = HEADER.pack(MAGIC, n, scale, *origin) + planes.tobytes() + inten.tobytes()
    blob = gzip.compress(raw, compresslevel=level, mtime=0)
    return blob, {"points": n, "dropped": int((~keep).sum()), "bytes": len(blob), "scale": scale}


def shown_positions(xyz: np.ndarray, scale: float = DEFAULT_SCALE) -> np.ndarray:
    """(N, 3) positions as the browser shows them: on the payload's steps about the sensor, exactly
    as ``decode_payload(encode_payload(...))`` returns them (float32)."""
    q = np.rint(np.asarray(xyz, dtype=np.float32)[:, :3].astype(np.float64) / scale)
    return (q * np.float32(scale).astype(np.float64)).astype(np.float32)


def decode_payload(blob: bytes) -> np.ndarray:
    """Inverse of ``encode_payload`` (either layout): (N, 4) float32 points (positions within scale / 2)."""
    try:
        raw = gzip.decompress(blob)
    except (OSError, EOFError) as exc:
        raise InputError(f"payload is not gzip data ({exc})") from None
    if len(raw) < HEADER.size:
        raise InputError("payload header is truncated")
    magic, n, scale, ox, oy, oz = HEADER.unpack_from(raw)
    if magic not in (MAGIC, MAGIC_V1):
        raise InputError(f"payload magic is {magic!r}, expected {MAGIC!r}")
    expected = HEADER.size + n * 7
    if len(raw) != expected:
        raise InputError(f"payload holds {len(raw)} bytes, expected {expected} for {n} points")
    body = np.frombuffer(raw, dtype=np.uint8, count=n * 6, offset=HEADER.size)
    if magic == MAGIC_V1:
        q = body.view("<i2").reshape(n, 3)
    else:
        planes = body.reshape(3, 2, n).astype(np.uint16)
        q = _undo_deltas(planes[:, 0] | (planes[:, 1] << 8))
    inten = np.frombuffer(raw, dtype=np.uint8, count=n, offset=HEADER.size + n * 6)
    out = np.empty((n, 4), dtype=np.float32)
    out[:, :3] = q.astype(np.float64) * scale + np.array([ox, oy, oz])
    out[:, 3] = inten / 255.0
    return out
