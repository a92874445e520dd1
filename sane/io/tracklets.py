"""KITTI raw ``tracklet_labels.xml`` (boost serialization XML) -> per-frame LiDAR ``Labels``.

Structure: ``boost_serialization/tracklets/item`` per tracklet, with ``objectType``, ``h``, ``w``,
``l``, ``first_frame`` and ``poses/item`` per frame holding ``tx ty tz rx ry rz`` (velodyne frame),
``state``, ``occlusion``, ``truncation``... ``tz`` is the BOTTOM of the box, so the geometric centre
is at ``tz + h / 2``; yaw is ``rz``. The track id is the tracklet's index in the file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from sane.boxes import wrap_yaw
from sane.errors import InputError
from sane.scene import Labels

# raw tracklet type names that differ from the KITTI benchmark's
CLASS_NAMES = {"Person (sitting)": "Person_sitting"}


def _text(node, tag: str, path, where: str) -> str:
    child = node.find(tag)
    if child is None or child.text is None or not child.text.strip():
        raise InputError(f"{where} lacks <{tag}>", path)
    return child.text.strip()


def _num(node, tag: str, path, where: str, integer: bool = False, default=None):
    if default is not None and node.find(tag) is None:
        return default
    text = _text(node, tag, path, where)
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}: <{tag}> is not a number: {text[:40]!r}", path) from None
    if not np.isfinite(value):
        raise InputError(f"{where}: <{tag}> is NaN or inf", path)
    if integer:
        if value != int(value) or abs(value) >= 2**31:
            raise InputError(f"{where}: <{tag}> is not a 32-bit integer: {text[:40]!r}", path)
        return int(value)
    return value


def read_tracklets(path) -> dict[int, Labels]:
    """{frame number: Labels} for every frame some tracklet covers."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path) from None
    if b"<!ENTITY" in raw:
        raise InputError("tracklet XML declares entities (refused)", path)
    try:
        root = ET.fromstring(raw)
    except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: unknown encoding
        raise InputError(f"tracklet XML is malformed: {exc}", path) from None
    tracklets = root if root.tag == "tracklets" else root.find("tracklets")
    if tracklets is None:
        raise InputError("tracklet XML has no <tracklets> element", path)
    rows: dict[int, list] = {}
    for tid, item in enumerate(tracklets.findall("item")):
        where = f"tracklet {tid}"
        cls = _text(item, "objectType", path, where)
        cls = CLASS_NAMES.get(cls, cls)
        h, w, l = (_num(item, k, path, where) for k in ("h", "w", "l"))
        if min(h, w, l) <= 0:
            raise InputError(f"{where}: h, w, l must be positive", path)
        first = _num(item, "first_frame", path, where, integer=True)
        if first < 0:
            raise InputError(f"{where}: first_frame is negative", path)
        poses = item.find("poses")
        if poses is None:
            raise InputError(f"{where} lacks <poses>", path)
        for k, pose in enumerate(poses.findall("item")):
            pw = f"{where} pose {k}"
            tx, ty, tz, rz = (_num(pose, t, path, pw) for t in ("tx", "ty", "tz", "rz"))
            occ = _num(pose, "occlusion", path, pw, integer=True, default=-1)
            trunc = _num(pose, "truncation", path, pw, integer=True, default=-1)
            box = [tx, ty, tz + h / 2.0, l, w, h, rz]
            if not np.isfinite(box).all():
                raise InputError(f"{pw}: values out of range", path)
            rows.setdefault(first + k, []).append((box, cls, tid, occ, trunc))
    out = {}
    for frame in sorted(rows):
        r = rows[frame]
        boxes = np.array([x[0] for x in r], dtype=np.float64)
        boxes[:, 6] = wrap_yaw(boxes[:, 6])
        out[frame] = Labels(
            boxes,
            [x[1] for x in r],
            np.array([x[2] for x in r], dtype=np.int64),
            {
                "occlusion": np.array([x[3] for x in r], dtype=np.int64),
                "truncation": np.array([x[4] for x in r], dtype=np.int64),
            },
        )
    return out
