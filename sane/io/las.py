"""ASPRS LAS / LAZ point files (versions 1.0-1.4, every point format), read and written with ``laspy``.

Many sensor tools record LiDAR as LAS, or as LAZ (LAS compressed by LASzip), decompressed here by
laspy's ``lazrs`` backend. Either suffix reads either kind: the header says whether the points are
compressed. Coordinates are the header's scaled values (``X * scale + offset``); intensity is the
16-bit ``intensity`` field, returned in [0, 1] by one rule per file: a file whose largest intensity
is <= 255 was written by an 8-bit sensor tool (the LAS spec asks for the full 16-bit range, many
writers store 0-255 instead, e.g. the aiMotive sample's 0-254) and is divided by 255, any other by
65535. Other fields (returns, classification, GPS time, colours, EVLRs) are not read.

The header is checked before the points are read: the version, the point count (and the file's
bytes, and a LAZ file's uncompressed bytes) against ``ReadLimits``, finite non-zero scales and
offsets, that the file holds all the points it announces (uncompressed) or a chunk table that fits
them (LAZ). Every defect raises ``InputError`` naming the file; laspy's and lazrs's own
exceptions never escape.

Written files are LAS 1.2, point format 0, 1 mm coordinates (finer than any LiDAR's ranging
accuracy) around the points' rounded centre, and intensity x 255 (8-bit, so the rule above reads it
back; the platform's web payload keeps 8 bits too).
"""

from __future__ import annotations

import io
import os
import struct

import laspy
import numpy as np

from sane.errors import InputError
from sane.io.limits import ReadLimits, limits_or_default

try:
    import lazrs
except ImportError:  # laspy without its LAZ backend: .las still reads, .laz says what is missing
    lazrs = None

SUFFIXES = (".las", ".laz")
WRITE_SCALE = 0.001  # metres per LAS integer step of the files written here
_INT32 = 2**31 - 1
_HEADER_BYTES = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}  # public header block of LAS 1.minor
_VLR_HEADER = 54  # bytes of a VLR's own header


def laz_backends() -> tuple:
    """The LAZ backend laspy decompresses with here: lazrs, one thread (empty when it is missing).

    One thread: reads run side by side in the web process and the Celery workers, and on a LiDAR
    frame it is as fast as lazrs's parallel decompressor."""
    return () if lazrs is None else (laspy.LazBackend.Lazrs,)


def intensity_scale(raw: np.ndarray) -> float:
    """255 for a file of 8-bit intensities (largest <= 255), else 65535 (the LAS spec's range)."""
    return 255.0 if raw.size == 0 or int(raw.max()) <= 255 else 65535.0


def _check_fixed_header(head: bytes, size: int, path, limits: ReadLimits) -> None:
    """The public header block's sizes and counts, before laspy reads the VLRs and points (laspy
    would loop over any number of VLRs a corrupt header announces)."""
    if head[:4] != b"LASF":
        raise InputError("not a LAS/LAZ file (no LASF signature)", path)
    if len(head) < 26:
        raise InputError(f"LAS header truncated: {len(head)} bytes", path)
    major, minor = head[24], head[25]
    if major != 1 or minor > 4:
        raise InputError(f"unsupported LAS version {major}.{minor} (1.0 to 1.4 are read)", path)
    least = _HEADER_BYTES[minor]
    if len(head) < least:
        raise InputError(f"LAS header truncated: {len(head)} of {least} bytes", path)
    header_size, to_points, n_vlrs = struct.unpack_from("<HII", head, 94)
    n = struct.unpack_from("<I", head, 107)[0]
    if minor == 4:
        n = max(n, struct.unpack_from("<Q", head, 247)[0])  # the legacy count may be 0
    if not least <= header_size <= to_points <= size:
        raise InputError(f"LAS header sizes are inconsistent (header {header_size} bytes, points at "
                         f"byte {to_points}, file {size:,} bytes)", path)
    if n_vlrs * _VLR_HEADER > to_points - header_size:
        raise InputError(f"LAS header announces {n_vlrs:,} VLRs, more than fit before the points",
                         path)
    if n == 0:
        raise InputError("LAS file holds no points (its header announces 0)", path)
    limits.check_points(n, path)


def _check_header(header, fh, size: int, path, limits: ReadLimits) -> int:
    """The announced point count, once laspy's header is found sound and within ``limits``."""
    n = int(header.point_count)
    if n <= 0:
        raise InputError("LAS file holds no points (its header announces 0)", path)
    limits.check_points(n, path)
    scales, offsets = np.asarray(header.scales, float), np.asarray(header.offsets, float)
    if not (np.isfinite(scales).all() and np.isfinite(offsets).all()) or (scales == 0).any():
        raise InputError(f"LAS header scale {scales.tolist()} / offset {offsets.tolist()} must be "
                         "finite numbers, scales non-zero", path)
    if header.are_points_compressed:
        _check_laz(header, fh, size, n, path, limits)
    else:
        need = int(header.offset_to_point_data) + n * int(header.point_format.size)
        if size < need:
            raise InputError(f"LAS data truncated: {size:,} bytes, {need:,} needed for {n:,} points",
                             path)
    return n


def _check_laz(header, fh, size: int, n: int, path, limits: ReadLimits) -> None:
    """The LASzip VLR and chunk table, before lazrs reads them: lazrs allocates whatever they
    announce, and a failed allocation in Rust aborts the process instead of raising."""
    if not laz_backends():
        raise InputError("LAZ (compressed) file, but no LAZ backend is installed: "
                         "pip install 'laspy[lazrs]'", path)
    vlrs = [v for v in header.vlrs if getattr(v, "record_id", None) == 22204
            and getattr(v, "user_id", "") == "laszip encoded"]
    if not vlrs:
        raise InputError("LAZ file has no LASzip VLR (not compressed by LASzip?)", path)
    try:
        vlr = lazrs.LazVlr(bytes(vlrs[0].record_data))
        item_size = int(vlr.item_size())
    except Exception as exc:  # noqa: BLE001 - lazrs raises LazrsError (or ValueError) on a bad VLR
        raise InputError(f"LAZ file's LASzip VLR is corrupt: {_why(exc)}", path) from None
    if item_size != int(header.point_format.size):
        raise InputError(f"LASzip VLR describes {item_size}-byte points, the header "
                         f"{header.point_format.size}-byte ones", path)
    limits.check_bytes(n * item_size, path, what="LAZ point data (uncompressed)")
    start = int(header.offset_to_point_data)
    fh.seek(start)
    table = int.from_bytes(fh.read(8), "little", signed=True)
    if table == -1:  # a writer that could not seek back stores the offset at the very end
        fh.seek(max(size - 8, 0))
        table = int.from_bytes(fh.read(8), "little", signed=True)
    if not start + 8 <= table <= size - 8:
        raise InputError(f"LAZ chunk table offset {table:,} lies outside the point data "
                         f"(bytes {start + 8:,} to {size - 8:,}): truncated or corrupt", path)
    fh.seek(table)
    version, chunks = struct.unpack("<II", fh.read(8))
    if version != 0 or not 1 <= chunks <= n:
        raise InputError(f"LAZ chunk table (version {version}, {chunks:,} chunks for {n:,} points) "
                         "is corrupt", path)
    try:
        fh.seek(start)
        entries = lazrs.read_chunk_table(fh, vlr)
    except Exception as exc:  # noqa: BLE001 - lazrs raises LazrsError on a corrupt table
        raise InputError(f"LAZ chunk table is corrupt: {_why(exc)}", path) from None
    counts = np.array([e[0] for e in entries], dtype=np.float64)
    sizes = np.array([e[1] for e in entries], dtype=np.float64)
    if len(entries) != chunks or (counts < 1).any() or counts.sum() < n or (sizes < 0).any() \
            or sizes.sum() > table - start - 8:
        raise InputError("LAZ chunk table does not fit the header's point count or the file's size "
                         "(truncated or corrupt)", path)
    fh.seek(start)  # where laspy left the file, and where its point reader begins


def read_las(path, limits: ReadLimits | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float64 scaled x, y, z and (N,) float64 intensity in [0, 1] of a LAS or LAZ file."""
    limits = limits_or_default(limits)
    try:
        fh = open(path, "rb")  # noqa: SIM115 - closed by the with below; laspy reads from it
    except OSError as exc:
        raise InputError(f"cannot read LAS file: {exc.strerror or exc}", path) from None
    with fh:
        try:
            size = os.fstat(fh.fileno()).st_size
            if size == 0:
                raise InputError("point file is empty", path)
            limits.check_bytes(size, path)
            _check_fixed_header(fh.read(_HEADER_BYTES[4]), size, path, limits)
            fh.seek(0)
            try:
                reader = laspy.LasReader(fh, closefd=False, laz_backend=laz_backends(),
                                         read_evlrs=False)
            except Exception as exc:  # noqa: BLE001 - laspy raises LaspyException, struct.error...
                raise InputError(f"not a readable LAS/LAZ file: {_why(exc)}", path) from None
            n = _check_header(reader.header, fh, size, path, limits)
            try:
                with np.errstate(over="ignore", invalid="ignore"):  # inf/NaN: reported by the caller
                    points = reader.read_points(n)
                    xyz = np.column_stack([np.asarray(points.x, dtype=np.float64),
                                           np.asarray(points.y, dtype=np.float64),
                                           np.asarray(points.z, dtype=np.float64)])
                raw = np.asarray(points.intensity, dtype=np.uint16)
            except Exception as exc:  # noqa: BLE001 - a corrupt body fails in laspy, numpy or lazrs
                raise InputError(f"LAS/LAZ point data is corrupt or truncated: {_why(exc)}",
                                 path) from None
        except OSError as exc:
            raise InputError(f"cannot read LAS file: {exc.strerror or exc}", path) from None
    if len(xyz) != n or len(raw) != n:
        raise InputError(f"LAS/LAZ point data truncated: {len(xyz):,} of {n:,} points", path)
    return xyz, raw.astype(np.float64) / intensity_scale(raw)


def _why(exc: Exception) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def encode_las(points: np.ndarray, compress: bool, path=None) -> bytes:
    """The bytes of a LAS (``compress=False``) or LAZ file for validated float32 (N, 4) points."""
    pts = np.asarray(points, dtype=np.float64)
    offsets = np.round((pts[:, :3].min(axis=0) + pts[:, :3].max(axis=0)) / 2.0) if len(pts) \
        else np.zeros(3)
    steps = np.abs(pts[:, :3] - offsets) / WRITE_SCALE
    if len(pts) and float(steps.max()) >= _INT32:
        raise InputError(f"points span more than LAS can hold at {WRITE_SCALE} m steps "
                         f"({_INT32 * WRITE_SCALE * 2:,.0f} m)", path)
    if compress and not laz_backends():
        raise InputError("cannot write LAZ: no LAZ backend is installed: pip install 'laspy[lazrs]'",
                         path)
    header = laspy.LasHeader(point_format=0, version="1.2")
    header.scales = np.full(3, WRITE_SCALE)
    header.offsets = offsets
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.intensity = np.round(np.clip(pts[:, 3], 0.0, 1.0) * 255.0).astype(np.uint16)
    buf = io.BytesIO()
    las.write(buf, do_compress=compress, laz_backend=laz_backends() if compress else None)
    return buf.getvalue()
