"""Point cloud files -> the shared float32 (N, 4) x, y, z, intensity array, and back.

Formats, chosen by the file name (or ``fmt=``, a suffix to use instead of the file's own):

- ``.pcd.bin``: nuScenes, float32 N x 5 (x, y, z, intensity 0-255, ring); ring is dropped;
- ``.bin``: KITTI, float32 N x 4 (x, y, z, reflectance); ``columns=5`` reads nuScenes-style files
  with another name (``columns`` is the float32 values per point, at least 3);
- ``.npy``: a float array N x >=3 (x, y, z[, intensity, ...]) or a structured array with fields
  x, y, z and intensity/reflectance/i;
- ``.pcd``: PCL point cloud data, ascii / binary / binary_compressed (``sane.io.pcd``);
- ``.las`` / ``.laz``: ASPRS LAS 1.0-1.4, plain or LASzip-compressed, scaled coordinates
  (``sane.io.las``, through laspy and its lazrs backend).

Intensity rule (the result is always in [0, 1]): sources known to be 0-255 (nuScenes 5-column
files, 8-bit integer PCD fields) are divided by 255, 16-bit integer PCD fields by 65535; LAS/LAZ
intensity (a 16-bit field that many writers fill with 8-bit values) is divided by 255 when the file's
largest value is <= 255, else by 65535; any other source (KITTI .bin, .npy, float PCD fields) is kept
when its maximum is <= 1 and otherwise taken as 0-255 and divided by 255; finally values are clipped
to [0, 1]. A missing intensity is 0.

Every defect of a file (size, shape, NaN/inf, header, truncation, no points, unknown suffix) raises
``InputError`` naming the file; no other exception escapes on bad bytes. ``limits``
(``sane.io.limits.ReadLimits``, defaults 2,000,000 points and 200 MiB) are checked before the file
is read whole: the point count from the size (``.bin``), the header (``.pcd``, ``.las``/``.laz``) or
the shape (``.npy``).
"""

from __future__ import annotations

import io
import os

import numpy as np

from sane.errors import InputError
from sane.io import las, pcd
from sane.io.files import atomic_write
from sane.io.limits import ReadLimits, limits_or_default

_F32_MAX = float(np.finfo(np.float32).max)  # larger coordinates would turn into inf
SUFFIXES = (".pcd.bin", ".bin", ".npy", ".pcd", *las.SUFFIXES)


def suffix_of(path) -> str:
    """The format suffix of a file name ('' when it is none of SUFFIXES)."""
    name = os.path.basename(os.fspath(path)).lower()
    return next((s for s in SUFFIXES if name.endswith(s)), "")


def normalise_intensity(raw: np.ndarray, scale_255: bool = False, dtype=None) -> np.ndarray:
    """Raw intensities -> [0, 1] by the module's rule (``dtype``: the source field's type)."""
    x = np.asarray(raw, dtype=np.float64)
    if dtype is not None and np.dtype(dtype).kind in "iu" and np.dtype(dtype).itemsize <= 2:
        scale = 255.0 if np.dtype(dtype).itemsize == 1 else 65535.0
    elif scale_255 or (x.size and float(np.max(x)) > 1.0):
        scale = 255.0
    else:
        scale = 1.0
    return np.clip(x / scale, 0.0, 1.0)


def _finish(xyz, intensity, path, drop_nonfinite: bool) -> np.ndarray:
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    intensity = np.asarray(intensity, dtype=np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):  # NaN compares False: counted as not finite
        ok = (np.abs(xyz) <= _F32_MAX).all(axis=1) & np.isfinite(intensity)
    if not ok.all():
        if not drop_nonfinite:
            raise InputError(f"{int((~ok).sum())} point(s) hold NaN or inf values (or coordinates "
                             "beyond float32)", path)
        xyz, intensity = xyz[ok], intensity[ok]
    if xyz.shape[0] == 0:
        raise InputError("point cloud holds no points", path)
    return np.column_stack([xyz, intensity]).astype(np.float32)


def _read_bin(path, columns: int, scale_255: bool, drop_nonfinite: bool,
              limits: ReadLimits) -> np.ndarray:
    size = _size(path)
    width = 4 * columns
    if size % width:
        hint = next((f" (a multiple of {4 * c} bytes: pass columns={c}?)"
                     for c in (4, 5) if c != columns and size % (4 * c) == 0), "")
        raise InputError(
            f"file size {size} bytes is not a multiple of {width} ({columns} float32 values per "
            f"point){hint}", path)
    limits.check_points(size // width, path)
    limits.check_bytes(size, path)
    try:
        arr = np.fromfile(path, dtype="<f4").reshape(-1, columns)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read point file: {exc}", path) from None
    raw = arr[:, 3].astype(np.float64) if columns >= 4 else np.zeros(arr.shape[0])
    return _finish(arr[:, :3], _norm_keep_nan(raw, scale_255=scale_255), path, drop_nonfinite)


def _size(path) -> int:
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise InputError(f"cannot read point file: {exc.strerror or exc}", path) from None
    if size == 0:
        raise InputError("point file is empty", path)
    return size


def _read_npy(path, drop_nonfinite: bool, limits: ReadLimits) -> np.ndarray:
    size = _size(path)
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            offset = fh.tell()
    except Exception as exc:  # noqa: BLE001 - numpy raises ValueError, EOFError, SyntaxError... on bad headers
        raise InputError(f"not a readable .npy file: {exc}", path) from None
    if dtype.hasobject:
        raise InputError(".npy file holds Python objects (refused)", path)
    need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize if shape else dtype.itemsize
    if size - offset < need:
        raise InputError(f".npy data truncated: {size - offset} of {need} bytes", path)
    limits.check_points(int(shape[0]) if shape else 1, path)
    limits.check_bytes(size, path)
    try:
        arr = np.load(path, allow_pickle=False, mmap_mode="r")
        arr = np.array(arr)
    except Exception as exc:  # noqa: BLE001 - a corrupt file fails in numpy's parser or mmap with many types
        raise InputError(f"not a readable .npy file: {exc}", path) from None
    if arr.dtype.names:
        names = {n.lower(): n for n in arr.dtype.names}
        missing = [n for n in "xyz" if n not in names]
        if missing or arr.ndim != 1:
            raise InputError(f"structured .npy needs 1-D fields x, y, z (has {arr.dtype.names})",
                             path)
        try:
            xyz = np.column_stack([arr[names[n]].astype(np.float64) for n in "xyz"])
            key = next((names[n] for n in pcd.INTENSITY_FIELDS if n in names), None)
            raw = np.zeros(len(arr)) if key is None else arr[key].astype(np.float64)
            src_dtype = None if key is None else arr.dtype[key]
        except (TypeError, ValueError) as exc:
            raise InputError(f"structured .npy fields are not numeric: {exc}", path) from None
    else:
        if arr.ndim != 2 or arr.shape[1] < 3:
            raise InputError(f".npy array must be N x >=4 (x, y, z, intensity), got {arr.shape}",
                             path)
        if arr.dtype.kind not in "fiu":
            raise InputError(f".npy array must be numeric, got {arr.dtype}", path)
        xyz = arr[:, :3].astype(np.float64)
        raw = arr[:, 3].astype(np.float64) if arr.shape[1] >= 4 else np.zeros(arr.shape[0])
        src_dtype = None
    return _finish(xyz, _norm_keep_nan(raw, src_dtype), path, drop_nonfinite)


def _norm_keep_nan(raw, dtype=None, scale_255: bool = False) -> np.ndarray:
    """``normalise_intensity`` that leaves NaN/inf in place for ``_finish`` to report."""
    bad = ~np.isfinite(raw)
    out = normalise_intensity(np.where(bad, 0.0, raw), scale_255=scale_255, dtype=dtype)
    out[bad] = np.nan
    return out


def read_points(path, *, columns: int | None = None, fmt: str | None = None,
                drop_nonfinite: bool = False, limits: ReadLimits | None = None) -> np.ndarray:
    """Read a point file into float32 (N, 4) x, y, z, intensity in [0, 1].

    ``columns``: float32 values per point of a ``.bin`` file (default 4, or 5 for ``.pcd.bin``).
    ``fmt``: a suffix (one of ``SUFFIXES``: ``".bin"``, ``".pcd.bin"``, ``".npy"``, ``".pcd"``,
    ``".las"``, ``".laz"``) overriding the name.
    ``drop_nonfinite``: drop points holding NaN/inf (PCL's "invalid point") instead of refusing.
    ``limits``: the most points and file bytes accepted (default ``ReadLimits()``), checked first.
    """
    path = os.fspath(path)
    limits = limits_or_default(limits)
    suffix = suffix_of("x" + fmt) if fmt else suffix_of(path)
    if not suffix:
        raise InputError(
            f"unknown point cloud format (expected a name ending in {', '.join(SUFFIXES)})", path)
    if columns is not None and (not isinstance(columns, (int, np.integer)) or columns < 3):
        raise InputError(f"columns must be an integer >= 3, got {columns!r}", path)
    if suffix in (".bin", ".pcd.bin"):
        cols = columns if columns is not None else (5 if suffix == ".pcd.bin" else 4)
        return _read_bin(path, int(cols), scale_255=cols == 5, drop_nonfinite=drop_nonfinite,
                         limits=limits)
    if suffix == ".npy":
        with np.errstate(all="ignore"):  # odd dtypes cast to NaN/inf, which _finish reports
            return _read_npy(path, drop_nonfinite, limits)
    if suffix in las.SUFFIXES:
        xyz, intensity = las.read_las(path, limits)
        return _finish(xyz, intensity, path, drop_nonfinite)
    xyz, raw, dtype = pcd.read_pcd(path, limits)
    return _finish(xyz, _norm_keep_nan(raw, dtype), path, drop_nonfinite)


def as_points(points, path=None) -> np.ndarray:
    """Validate points for writing: (N, 3) or (N, >=4) finite numbers -> float32 (N, 4)."""
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("points are not numeric", path) from None
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise InputError(f"points must have shape (N, 4), got {arr.shape}", path)
    if arr.shape[1] == 3:
        arr = np.column_stack([arr, np.zeros(arr.shape[0])])
    arr = arr[:, :4]
    if not np.isfinite(arr).all():
        raise InputError("points hold NaN or inf values", path)
    return arr.astype(np.float32)


def write_points(path, points) -> None:
    """Write (N, 4) points as ``.bin`` (KITTI N x 4), ``.pcd.bin`` (nuScenes N x 5, intensity
    x 255, ring 0), ``.npy`` (float32 N x 4), ``.pcd`` (binary) or ``.las`` / ``.laz`` (1 mm
    coordinates, intensity x 255; ``sane.io.las``), chosen by the name; atomically."""
    path = os.fspath(path)
    pts = as_points(points, path)
    suffix = suffix_of(path)
    if suffix == ".bin":
        atomic_write(path, pts.astype("<f4").tobytes())
    elif suffix == ".pcd.bin":
        five = np.column_stack([pts[:, :3], pts[:, 3] * 255.0, np.zeros(len(pts))])
        atomic_write(path, five.astype("<f4").tobytes())
    elif suffix == ".npy":
        buf = io.BytesIO()
        np.save(buf, pts.astype("<f4"), allow_pickle=False)
        atomic_write(path, buf.getvalue())
    elif suffix == ".pcd":
        atomic_write(path, pcd.encode_pcd(pts, "binary"))
    elif suffix in las.SUFFIXES:
        atomic_write(path, las.encode_las(pts, compress=suffix == ".laz", path=path))
    else:
        raise InputError(f"cannot write points to this name (use one of {', '.join(SUFFIXES)})",
                         path)


def write_pcd(path, points, data: str = "ascii") -> None:
    """Write (N, 4) points as a PCD file with ``DATA ascii | binary | binary_compressed``."""
    path = os.fspath(path)
    pts = as_points(points, path)
    if data not in pcd.DATA_KINDS:
        raise InputError(f"unknown PCD DATA kind {data!r} (expected one of {pcd.DATA_KINDS})", path)
    atomic_write(path, pcd.encode_pcd(pts, data))


__all__ = ["read_points", "write_points", "write_pcd", "normalise_intensity", "suffix_of",
           "as_points", "SUFFIXES"]
