"""KITTI calibration and label files, read into ``Calibration`` / ``Labels`` and written back.

Calibration comes in three spellings, all read by ``read_kitti_calib``:
object benchmark (``P2:``, ``R0_rect:``, ``Tr_velo_to_cam:``), tracking devkit (``P2``, ``R_rect``,
``Tr_velo_cam``, no colon), and raw drives (``read_kitti_raw_calib``: ``calib_cam_to_cam.txt`` with
``R_rect_00`` / ``P_rect_02`` and ``calib_velo_to_cam.txt`` with ``R`` / ``T``).
``rect_from_velo = R_rect (4x4) @ Tr_velo_cam (4x4)``. The other numeric keys go to
``Calibration.extra``: 12 values of a ``Tr*`` key as a 4x4 matrix, other 12 values as 3x4, 9 as 3x3,
anything else flat.

Labels: ``label_2`` rows ``type truncated occluded alpha x1 y1 x2 y2 h w l x y z ry [score]`` and
``label_02`` rows ``frame track_id`` + the same. Boxes are converted to the LiDAR frame with
``sane.boxes.kitti_camera_to_lidar``; truncated, occluded, alpha, bbox2d (and score) stay in
``Labels.attrs`` so the writers reproduce the file; DontCare rows only keep their image box, in
``Labels.dontcare``. Writers print 12 significant digits: boxes read back equal within 1e-9 m.
"""

from __future__ import annotations

import os

import numpy as np

from sane.boxes import corners_3d, kitti_camera_to_lidar, lidar_to_kitti_camera, wrap_yaw
from sane.errors import InputError
from sane.io.files import atomic_write, text_lines
from sane.scene import Calibration, Labels

RECT_KEYS = ("R0_rect", "R_rect")
VELO_KEYS = ("Tr_velo_to_cam", "Tr_velo_cam")
IMU_KEYS = ("Tr_imu_to_velo", "Tr_imu_velo")


# --- calibration --------------------------------------------------------------------------------


def read_key_values(path) -> dict[str, np.ndarray | None]:
    """``KEY[:] v v v`` lines -> {KEY: float64 values}; None where the values are not numbers."""
    out: dict[str, np.ndarray | None] = {}
    for _, line in text_lines(path):
        key, *values = line.split()
        key = key.rstrip(":")
        try:
            out[key] = np.array([float(v) for v in values], dtype=np.float64)
        except ValueError:
            out[key] = None
    return out


def _matrix(values: dict, keys, size: int, path) -> np.ndarray:
    key = next((k for k in keys if k in values), None)
    if key is None:
        raise InputError(f"calibration lacks {' / '.join(keys)}", path)
    v = values[key]
    if v is None or v.size != size:
        got = "non-numeric values" if v is None else f"{v.size} values"
        raise InputError(f"calibration key {key} needs {size} numbers, got {got}", path)
    if not np.isfinite(v).all():
        raise InputError(f"calibration key {key} holds NaN or inf", path)
    return v


def _homogeneous(m: np.ndarray) -> np.ndarray:
    """3x3 or 3x4 -> 4x4."""
    out = np.eye(4)
    out[: m.shape[0], : m.shape[1]] = m
    return out


def _extra(values: dict, used) -> dict:
    extra = {}
    for key, v in values.items():
        if key in used or v is None:
            continue
        if v.size == 12:
            extra[key] = _homogeneous(v.reshape(3, 4)) if key.startswith("Tr") else v.reshape(3, 4)
        elif v.size == 9:
            extra[key] = v.reshape(3, 3)
        else:
            extra[key] = v
    return extra


def read_kitti_calib(path) -> Calibration:
    """An object-benchmark or tracking-devkit calib file -> ``Calibration``."""
    values = read_key_values(path)
    p2 = _matrix(values, ("P2",), 12, path).reshape(3, 4)
    rect = _matrix(values, RECT_KEYS, 9, path).reshape(3, 3)
    velo = _matrix(values, VELO_KEYS, 12, path).reshape(3, 4)
    with np.errstate(all="ignore"):
        rect_from_velo = _homogeneous(rect) @ _homogeneous(velo)
    if not np.isfinite(rect_from_velo).all() or abs(np.linalg.det(rect_from_velo)) < 1e-12:
        raise InputError("calibration R_rect . Tr_velo_cam is not an invertible finite matrix",
                         path)
    return Calibration(rect_from_velo, p2, extra=_extra(values, ("P2",) + RECT_KEYS + VELO_KEYS))


def read_rt(path) -> np.ndarray:
    """A raw-drive ``R: 9 numbers`` / ``T: 3 numbers`` file (velo_to_cam, imu_to_velo) -> 4x4."""
    values = read_key_values(path)
    tr = np.eye(4)
    tr[:3, :3] = _matrix(values, ("R",), 9, path).reshape(3, 3)
    tr[:3, 3] = _matrix(values, ("T",), 3, path)
    return tr


def read_kitti_raw_calib(velo_to_cam_path, cam_to_cam_path, imu_to_velo_path=None) -> Calibration:
    """KITTI raw drive calibration files -> ``Calibration`` (camera 2, rectified by R_rect_00).

    ``extra`` gets ``Tr_velo_cam`` and, from ``calib_imu_to_velo.txt`` when given, ``Tr_imu_velo``.
    """
    tr = read_rt(velo_to_cam_path)
    c2c = read_key_values(cam_to_cam_path)
    rect = _homogeneous(_matrix(c2c, ("R_rect_00",), 9, cam_to_cam_path).reshape(3, 3))
    p2 = _matrix(c2c, ("P_rect_02",), 12, cam_to_cam_path).reshape(3, 4)
    extra = _extra(c2c, ("P_rect_02", "R_rect_00"))
    extra["Tr_velo_cam"] = tr
    size = c2c.get("S_rect_02")
    image_size = (1242, 375)
    if size is not None and size.size == 2 and np.isfinite(size).all() and (size > 0).all():
        image_size = (int(size[0]), int(size[1]))
    if imu_to_velo_path is not None:
        extra["Tr_imu_velo"] = read_rt(imu_to_velo_path)
    return Calibration(rect @ tr, p2, image_size=image_size, extra=extra)


def velo_from_imu(calib: Calibration, path=None) -> np.ndarray:
    """The 4x4 IMU -> LiDAR transform of a calibration (``Tr_imu_velo`` / ``Tr_imu_to_velo``)."""
    for key in IMU_KEYS:
        m = calib.extra.get(key)
        if m is not None:
            m = np.asarray(m, dtype=np.float64)
            return m if m.shape == (4, 4) else _homogeneous(m.reshape(3, 4))
    raise InputError(f"calibration lacks {' / '.join(IMU_KEYS)} (needed for poses)", path)


# --- labels -------------------------------------------------------------------------------------

_OBJ_FIELDS = (15, 16)
_TRK_FIELDS = (17, 18)


def _parse_rows(path, fields: tuple[int, int], lead: int):
    """Rows of a label file: (line, lead ints, type, 14 floats, score or nan)."""
    rows = []
    for lineno, line in text_lines(path):
        tok = line.split()
        if len(tok) not in fields:
            raise InputError(
                f"line {lineno}: expected {fields[0]} or {fields[1]} fields, got {len(tok)}", path)
        try:
            ints = [_int(t) for t in tok[:lead]]
            nums = [float(t) for t in tok[lead + 1:]]
        except ValueError as exc:
            raise InputError(f"line {lineno}: {exc}", path) from None
        if not np.isfinite(nums).all():
            raise InputError(f"line {lineno}: NaN or inf value", path)
        if nums[1] not in (-1.0, 0.0, 1.0, 2.0, 3.0):
            raise InputError(f"line {lineno}: occluded {tok[lead + 2]!r} is not an integer in "
                             "-1..3", path)
        if any(abs(v) >= 2**31 for v in ints):
            raise InputError(f"line {lineno}: frame / track_id out of range", path)
        score = nums[14] if len(nums) == 15 else np.nan
        rows.append((lineno, ints, tok[lead], nums[:14], score))
    return rows


def _int(token: str) -> int:
    value = float(token)
    if not np.isfinite(value) or value != int(value):
        raise ValueError(f"{token!r} is not an integer")
    return int(value)


def _labels_from_rows(rows, calib: Calibration, path, track_ids=None) -> Labels:
    if calib is None:
        raise InputError("KITTI labels need the frame's calibration to convert the boxes", path)
    objs = [r for r in rows if r[2] != "DontCare"]
    care = [r for r in rows if r[2] == "DontCare"]
    dontcare = np.array([r[3][3:7] for r in care], dtype=np.float64).reshape(-1, 4)
    if not objs:
        out = Labels.empty()
        out.dontcare = dontcare
        return out
    num = np.array([r[3] for r in objs], dtype=np.float64)
    bad = np.flatnonzero(np.any(num[:, 7:10] <= 0, axis=1))
    if bad.size:
        raise InputError(f"line {objs[bad[0]][0]}: box size h w l must be positive", path)
    with np.errstate(all="ignore"):
        boxes = kitti_camera_to_lidar(num[:, 10:13], num[:, 7:10], num[:, 13],
                                      calib.rect_from_velo)
    bad = np.flatnonzero(~np.isfinite(boxes).all(axis=1))
    if bad.size:
        raise InputError(f"line {objs[bad[0]][0]}: box values out of range", path)
    ids = np.full(len(objs), -1, dtype=np.int64) if track_ids is None else track_ids
    attrs = {
        "truncated": num[:, 0].copy(),
        "occluded": num[:, 1].astype(np.int64),
        "alpha": num[:, 2].copy(),
        "bbox2d": num[:, 3:7].copy(),
    }
    scores = np.array([r[4] for r in objs])
    if np.isfinite(scores).any():
        attrs["score"] = scores
    return Labels(boxes, [r[2] for r in objs], ids, attrs, dontcare)


def read_kitti_object_labels(path, calib: Calibration) -> Labels:
    """A ``label_2`` file -> ``Labels`` in the LiDAR frame (an empty file gives no boxes)."""
    rows = _parse_rows(path, _OBJ_FIELDS, 0)
    return _labels_from_rows(rows, calib, path)


def read_kitti_tracking_labels(path, calib: Calibration) -> dict[int, Labels]:
    """A ``label_02`` file -> {frame number: Labels}; frames without rows are absent."""
    rows = _parse_rows(path, _TRK_FIELDS, 2)
    for lineno, (frame, tid), *_ in rows:
        if frame < 0 or tid < -1:
            raise InputError(f"line {lineno}: frame must be >= 0 and track_id >= -1", path)
    by_frame: dict[int, list] = {}
    for r in rows:
        by_frame.setdefault(r[1][0], []).append(r)
    out = {}
    for frame in sorted(by_frame):
        fr = by_frame[frame]
        ids = np.array([r[1][1] for r in fr if r[2] != "DontCare"], dtype=np.int64)
        out[frame] = _labels_from_rows(fr, calib, path, track_ids=ids)
    return out


# --- writers ------------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    return f"{float(x):.12g}"


def _bbox_from_boxes(boxes: np.ndarray, calib: Calibration) -> np.ndarray:
    """Image-2 boxes of the projected 3D corners, clipped to the image (0s when behind)."""
    out = np.zeros((boxes.shape[0], 4))
    if not boxes.shape[0]:
        return out
    corners = corners_3d(boxes)
    w, h = calib.image_size
    for m in range(boxes.shape[0]):
        uv, depth = calib.project(corners[m])
        front = depth > 0.1
        if front.any():
            u, v = uv[front, 0], uv[front, 1]
            out[m] = [np.clip(u.min(), 0, w - 1), np.clip(v.min(), 0, h - 1),
                      np.clip(u.max(), 0, w - 1), np.clip(v.max(), 0, h - 1)]
    return out


def _object_fields(labels: Labels, calib: Calibration) -> list[list[str]]:
    """Per box: the 14 (or 15 with score) fields after the type, as strings."""
    n = len(labels)
    if n == 0:
        return []
    loc, hwl, ry = lidar_to_kitti_camera(labels.boxes, calib.rect_from_velo)
    a = labels.attrs
    truncated = a.get("truncated", np.zeros(n))
    occluded = a.get("occluded", np.zeros(n, dtype=np.int64))
    alpha = a.get("alpha")
    if alpha is None:
        alpha = wrap_yaw(ry - np.arctan2(loc[:, 0], loc[:, 2]))
    bbox = a.get("bbox2d")
    if bbox is None:
        bbox = _bbox_from_boxes(labels.boxes, calib)
    score = a.get("score")
    rows = []
    for m in range(n):
        f = [_fmt(truncated[m]), str(int(occluded[m])), _fmt(alpha[m])]
        f += [_fmt(v) for v in bbox[m]] + [_fmt(v) for v in hwl[m]] + [_fmt(v) for v in loc[m]]
        f.append(_fmt(ry[m]))
        if score is not None and np.isfinite(score[m]):
            f.append(_fmt(score[m]))
        rows.append(f)
    return rows


def _check(labels: Labels, path) -> None:
    if labels.boxes.shape != (len(labels.classes), 7) or len(labels.track_ids) != len(labels):
        raise InputError("labels: boxes, classes and track_ids have different lengths", path)
    if not np.isfinite(labels.boxes).all():
        raise InputError("labels: boxes hold NaN or inf", path)
    for cls in labels.classes:
        if not cls or any(ch.isspace() for ch in cls) or cls == "DontCare":
            raise InputError(f"labels: class name {cls!r} cannot be written to a KITTI file", path)


def write_kitti_object_labels(path, labels: Labels, calib: Calibration) -> None:
    """Write a ``label_2`` file: the boxes, then the DontCare regions."""
    _check(labels, path)
    lines = [" ".join([cls] + f) for cls, f in zip(labels.classes, _object_fields(labels, calib))]
    for x1, y1, x2, y2 in np.asarray(labels.dontcare).reshape(-1, 4):
        lines.append(f"DontCare -1 -1 -10 {_fmt(x1)} {_fmt(y1)} {_fmt(x2)} {_fmt(y2)} "
                     "-1 -1 -1 -1000 -1000 -1000 -10")
    atomic_write(path, "".join(line + "\n" for line in lines))


def write_kitti_tracking_labels(path, frames_labels, calib: Calibration) -> None:
    """Write a ``label_02`` file from [(frame number, Labels)], frames in increasing order,
    each frame's DontCare rows first (as the KITTI files have them)."""
    lines = []
    for frame, labels in sorted(frames_labels, key=lambda fl: int(fl[0])):
        _check(labels, path)
        frame = int(frame)
        for x1, y1, x2, y2 in np.asarray(labels.dontcare).reshape(-1, 4):
            lines.append(f"{frame} -1 DontCare -1 -1 -10 {_fmt(x1)} {_fmt(y1)} {_fmt(x2)} "
                         f"{_fmt(y2)} -1000 -1000 -1000 -10 -1 -1 -1")
        fields = _object_fields(labels, calib)
        for cls, tid, f in zip(labels.classes, labels.track_ids, fields):
            lines.append(" ".join([str(frame), str(int(tid)), cls] + f))
    atomic_write(path, "".join(line + "\n" for line in lines))


def frame_number(path) -> int:
    """``.../000042.bin`` -> 42; InputError when the stem is not a number."""
    stem = os.path.basename(os.fspath(path)).split(".")[0]
    if not stem.isdigit():
        raise InputError("frame file name is not a frame number", path)
    return int(stem)
