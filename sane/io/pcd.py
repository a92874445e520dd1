"""PCL's PCD point cloud files (``DATA ascii | binary | binary_compressed``), read and written.

Header lines (``#`` comments allowed) up to and including ``DATA``: ``VERSION``, ``FIELDS`` (or the
old ``COLUMNS``), ``SIZE``, ``TYPE`` (F float, I signed, U unsigned), ``COUNT`` (default 1 each),
``WIDTH``, ``HEIGHT``, ``VIEWPOINT``, ``POINTS`` (default WIDTH x HEIGHT), ``DATA``.

- ``ascii``: one point per line, values separated by blanks;
- ``binary``: little-endian packed records, one per point;
- ``binary_compressed``: uint32 compressed size, uint32 uncompressed size, then LZF data that
  expands to the fields one after another (all x values, then all y values, ...).

Fields ``x y z`` are required; intensity is taken from ``intensity``, ``reflectance`` or ``i``
(first match), else 0. The raw intensity is returned with its scale (see ``pointcloud``), which
normalises it. Every defect raises ``InputError`` naming the file.
"""

from __future__ import annotations

import io
import os

import numpy as np

from sane.errors import InputError
from sane.io import lzf
from sane.io.limits import ReadLimits, limits_or_default

INTENSITY_FIELDS = ("intensity", "reflectance", "i")
DATA_KINDS = ("ascii", "binary", "binary_compressed")
_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4",
          ("I", 8): "<i8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}
_MAX_HEADER = 64 * 1024  # a PCD header is a dozen short lines
_MAX_LZF_RATIO = 140  # one 3-byte LZF token yields at most 264 bytes


def _parse_header(raw: bytes, path) -> tuple[dict, int]:
    """Header fields and the byte offset where the data begins."""
    pos = 0
    header: dict[str, list[str]] = {}
    while True:
        end = raw.find(b"\n", pos, _MAX_HEADER)
        if end < 0:
            raise InputError("PCD header has no DATA line", path)
        try:
            line = raw[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise InputError("PCD header is not ASCII text (garbled header)", path) from None
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key == "COLUMNS":  # PCD 0.5 spelling
            key = "FIELDS"
        header[key] = values
        if key == "DATA":
            return header, pos


def _ints(header: dict, key: str, path, default=None) -> list[int]:
    if key not in header:
        if default is None:
            raise InputError(f"PCD header lacks {key}", path)
        return default
    try:
        return [int(v) for v in header[key]]
    except ValueError:
        values = " ".join(header[key])
        raise InputError(f"PCD header {key} is not integer: {values}", path) from None


def _layout(header: dict, path):
    """(field names, per-field numpy dtype, per-field count, number of points, data kind)."""
    if "FIELDS" not in header or not header["FIELDS"]:
        raise InputError("PCD header lacks FIELDS", path)
    names = header["FIELDS"]
    nf = len(names)
    sizes = _ints(header, "SIZE", path)
    types = [t.upper() for t in header.get("TYPE", [])]
    counts = _ints(header, "COUNT", path, default=[1] * nf)
    if not (len(sizes) == len(types) == len(counts) == nf):
        raise InputError(
            f"PCD header FIELDS/SIZE/TYPE/COUNT lengths differ ({nf}/{len(sizes)}/{len(types)}/"
            f"{len(counts)})", path)
    dtypes = []
    for name, t, s, c in zip(names, types, sizes, counts):
        if (t, s) not in _TYPES:
            raise InputError(f"PCD field {name!r} has unsupported TYPE {t} SIZE {s}", path)
        if c < 1 or c > 1 << 16:
            raise InputError(f"PCD field {name!r} has COUNT {c}", path)
        dtypes.append(np.dtype(_TYPES[(t, s)]))
    width = _ints(header, "WIDTH", path, default=[-1])
    height = _ints(header, "HEIGHT", path, default=[1])
    if len(width) != 1 or len(height) != 1:
        raise InputError("PCD header WIDTH/HEIGHT must be one integer each", path)
    default_points = [width[0] * height[0]] if width[0] >= 0 else None
    points = _ints(header, "POINTS", path, default=default_points)
    if len(points) != 1 or points[0] < 0:
        raise InputError(f"PCD header POINTS is invalid: {header.get('POINTS')}", path)
    if width[0] >= 0 and width[0] * height[0] != points[0]:
        raise InputError(
            f"PCD header WIDTH x HEIGHT ({width[0]} x {height[0]}) != POINTS ({points[0]})", path)
    kind = header["DATA"][0].lower() if header["DATA"] else ""
    if kind not in DATA_KINDS:
        raise InputError(f"PCD DATA type {kind!r} is unknown (expected one of {DATA_KINDS})", path)
    for need in ("x", "y", "z"):
        if need not in names:
            raise InputError(f"PCD has no {need!r} field (fields: {' '.join(names)})", path)
    return names, dtypes, counts, points[0], kind


def _pick(names) -> list[int | None]:
    """Field indices of x, y, z and intensity (None when the file has none)."""
    idx = [names.index("x"), names.index("y"), names.index("z")]
    lower = [n.lower() for n in names]
    inten = next((lower.index(n) for n in INTENSITY_FIELDS if n in lower), None)
    return idx + [inten]


def read_pcd(path, limits: ReadLimits | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.dtype | None]:
    """(N, 3) float64 xyz, (N,) float64 raw intensity, and the intensity field's dtype (or None).

    The header is read first: its point count and the file size are checked against ``limits``
    before the data is read.
    """
    limits = limits_or_default(limits)
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            head = fh.read(_MAX_HEADER)
            if not head:
                raise InputError("PCD file is empty", path)
            header, start = _parse_header(head, path)
            names, dtypes, counts, n, kind = _layout(header, path)
            limits.check_points(n, path)
            limits.check_bytes(size, path)
            raw = head + fh.read(max(0, limits.max_file_bytes + 1 - len(head)))
    except OSError as exc:
        raise InputError(f"cannot read PCD file: {exc.strerror or exc}", path) from None
    limits.check_bytes(len(raw), path)  # a file that grew since its stat
    body = raw[start:]
    picks = _pick(names)
    columns: list[np.ndarray | None] = []
    if kind == "ascii":
        columns = _ascii_columns(body, dtypes, counts, n, picks, path)
    elif kind == "binary":
        record = np.dtype([(f"f{k}", dt, (c,)) for k, (dt, c) in enumerate(zip(dtypes, counts))])
        need = n * record.itemsize
        if len(body) < need:
            raise InputError(
                f"PCD binary data truncated: {len(body)} bytes for {n} points of "
                f"{record.itemsize} bytes", path)
        rec = np.frombuffer(body, dtype=record, count=n)
        columns = [None if k is None else rec[f"f{k}"][:, 0].astype(np.float64) for k in picks]
    else:
        columns = _compressed_columns(body, dtypes, counts, n, picks, path, limits)
    xyz = np.column_stack(columns[:3]) if n else np.zeros((0, 3))
    if columns[3] is None:
        return xyz, np.zeros(n), None
    return xyz, columns[3], dtypes[picks[3]]


def _ascii_columns(body, dtypes, counts, n, picks, path):
    try:
        tokens = body.decode("ascii").split()
    except UnicodeDecodeError:
        raise InputError("PCD ascii data holds non-ASCII bytes", path) from None
    width = sum(counts)
    if len(tokens) != n * width:
        raise InputError(
            f"PCD ascii data has {len(tokens)} values, expected {n} points x {width}", path)
    try:
        values = np.array(tokens, dtype=np.float64).reshape(n, width)
    except ValueError:
        raise InputError("PCD ascii data holds a non-numeric value", path) from None
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return [None if k is None else values[:, offsets[k]] for k in picks]


def _compressed_columns(body, dtypes, counts, n, picks, path, limits: ReadLimits):
    if len(body) < 8:
        raise InputError("PCD binary_compressed data truncated (no size words)", path)
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
    sizes = [dt.itemsize * c * n for dt, c in zip(dtypes, counts)]
    if usize != sum(sizes):
        raise InputError(
            f"PCD binary_compressed uncompressed size {usize} != {sum(sizes)} expected for "
            f"{n} points", path)
    if len(body) - 8 < csize:
        raise InputError(
            f"PCD binary_compressed data truncated: {len(body) - 8} of {csize} bytes", path)
    if usize > max(csize, 1) * _MAX_LZF_RATIO:
        raise InputError("PCD binary_compressed sizes are inconsistent", path)
    limits.check_bytes(usize, path, what="PCD binary_compressed data (uncompressed)")
    try:
        data = lzf.decompress(body[8 : 8 + csize], usize)
    except ValueError as exc:
        raise InputError(f"PCD binary_compressed data is corrupt: {exc}", path) from None
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
    out = []
    for k in picks:
        if k is None:
            out.append(None)
            continue
        arr = np.frombuffer(data, dtype=dtypes[k], count=n * counts[k], offset=offsets[k])
        out.append(arr.reshape(n, counts[k])[:, 0].astype(np.float64))
    return out


def encode_pcd(points: np.ndarray, data: str = "ascii") -> bytes:
    """The bytes of a float32 ``x y z intensity`` PCD file for validated (N, 4) points."""
    if data not in DATA_KINDS:
        raise InputError(f"unknown PCD DATA kind {data!r} (expected one of {DATA_KINDS})")
    pts = np.ascontiguousarray(points, dtype="<f4")
    n = pts.shape[0]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode("ascii")
    if data == "ascii":
        text = io.StringIO()
        np.savetxt(text, pts, fmt="%.9g")  # 9 significant digits round-trip float32 exactly
        body = text.getvalue().encode("ascii")
    elif data == "binary":
        body = pts.tobytes()
    else:
        plain = np.ascontiguousarray(pts.T).tobytes()
        packed = lzf.compress(plain)
        body = np.array([len(packed), len(plain)], dtype="<u4").tobytes() + packed
    return header + body
