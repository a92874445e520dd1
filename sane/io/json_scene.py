"""Our JSON scene format (``sane-scene``), and the nuScenes sample ``boxes.json``; layout ``json``.

A ``sane-scene`` file (UTF-8 JSON)::

    {"format": "sane-scene", "version": 1, "scene_id": "drive_0005",
     "frames": [
       {"frame_id": "000000",                  # required, a string
        "points": "points/000000.bin",         # required, a file inside the JSON file's folder, in
                                               # any read_points format (.bin, .pcd, .las, .laz, ...)
        "points_format": ".bin",               # optional: suffix to read it as (see read_points)
        "index": 0,                            # optional: frame number (default: position)
        "pose": [[4 x 4]] | null,              # optional: world_from_lidar
        "timestamp": 0.0 | null,               # optional: seconds
        "calib": {"rect_from_velo": [[4x4]], "P2": [[3x4]], "image_size": [w, h]},  # optional
        "boxes": [{"box": [x, y, z, l, w, h, yaw],   # geometric centre, LiDAR frame
                   "class": "Car",
                   "track_id": 3,              # optional, default -1
                   "attrs": {"alpha": 0.1}}],  # optional; kept when every box of the frame has it
        "dontcare": [[x1, y1, x2, y2]],        # optional image regions
        "images": [{"camera": "CAM_FRONT",     # optional, one entry per camera (unique names)
                    "file": "images/000000.jpg",  # PNG or JPEG inside the JSON file's folder
                    "width": 1600, "height": 900,  # must equal the file's size
                    "projection": [12 numbers],  # 3x4 row-major, or "intrinsics": [9] (K, -> [K|0])
                    "cam_from_lidar": [16 numbers]}]}]}  # 4x4 row-major, LiDAR -> camera

The nuScenes ``boxes.json`` (``lidar_file``, ``objects`` with ``category``, ``bbox_3d`` in the same
[x, y, z, l, w, h, yaw] gravity-centre convention, ``num_lidar_pts``) is read as one single-frame
scene; categories map to KITTI names (``NUSCENES_TO_KITTI``; anything else -> Misc) and the original
category, num_lidar_pts, num_radar_pts and velocity stay in ``Labels.attrs``.

With ``ReadLimits(json_inside_folder=True)`` (the platform's import) a scene may name only files
inside its own folder (subfolders included): an absolute path, a ``..`` component, or a symlink that
resolves outside the folder is refused with ``InputError`` naming the entry. Image files must always
lie inside it; each is decoded at read time (``sane.io.images``), so a bad image fails the read.
Point files are read with the ``ReadLimits`` given (default ``ReadLimits()``).
"""

from __future__ import annotations

import functools
import json
import math
import os

import numpy as np

from sane.boxes import as_boxes
from sane.errors import InputError
from sane.io.files import atomic_write
from sane.io.images import images_to_json, read_json_images
from sane.io.limits import ReadLimits, limits_or_default
from sane.io.pointcloud import SUFFIXES, read_points, write_points
from sane.scene import Calibration, Frame, Labels, Scene

FORMAT = "sane-scene"
VERSION = 1
LAYOUT = "json"

NUSCENES_TO_KITTI = {
    "car": "Car", "truck": "Truck", "bus": "Truck", "trailer": "Truck",
    "construction_vehicle": "Truck", "pedestrian": "Pedestrian", "bicycle": "Cyclist",
    "motorcycle": "Cyclist", "traffic_cone": "Misc", "barrier": "Misc",
    # full nuScenes category names
    "vehicle.car": "Car", "vehicle.truck": "Truck", "vehicle.bus.bendy": "Truck",
    "vehicle.bus.rigid": "Truck", "vehicle.trailer": "Truck", "vehicle.construction": "Truck",
    "vehicle.bicycle": "Cyclist", "vehicle.motorcycle": "Cyclist",
    "movable_object.trafficcone": "Misc", "movable_object.barrier": "Misc",
}


def nuscenes_class(category: str) -> str:
    if category.startswith("human.pedestrian"):
        return "Pedestrian"
    return NUSCENES_TO_KITTI.get(category, "Misc")


def load_json(path) -> dict:
    try:
        with open(path, "rb") as fh:
            data = json.loads(fh.read().decode("utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path) from None
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise InputError(f"not valid JSON: {exc}", path) from None
    if not isinstance(data, dict):
        raise InputError("JSON top level must be an object", path)
    return data


def kind_of(data: dict) -> str | None:
    """'sane-scene', 'nuscenes' or None for a JSON object we do not read."""
    if data.get("format") == FORMAT:
        return FORMAT
    if "lidar_file" in data and "objects" in data:
        return "nuscenes"
    return None


def read_json(path, limits: ReadLimits | None = None) -> Scene:
    """Either JSON kind -> one Scene (points load lazily, within ``limits``)."""
    data = load_json(path)
    kind = kind_of(data)
    if kind == FORMAT:
        return read_json_scene(path, data, limits=limits)
    if kind == "nuscenes":
        return read_nuscenes_boxes(path, data, limits=limits)
    raise InputError(f"JSON is neither format {FORMAT!r} nor a nuScenes boxes.json", path)


def _finite_number(value) -> float | None:
    """A JSON number as a finite float, else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        value = float(value)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


def _need(obj: dict, key: str, path, where: str):
    if not isinstance(obj, dict) or key not in obj:
        raise InputError(f"{where} lacks key {key!r}", path)
    return obj[key]


def _matrix(value, shape, path, where):
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where} is not a numeric matrix", path) from None
    if m.shape != shape or not np.isfinite(m).all():
        dims = "x".join(str(d) for d in shape)
        raise InputError(f"{where} must be {dims} finite numbers", path)
    return m


def inside_folder(base, full) -> bool:
    """Whether ``full`` resolves (symlinks followed) to something inside the folder ``base``."""
    root = os.path.realpath(base)
    real = os.path.realpath(full)
    return real != root and os.path.commonpath([root, real]) == root


def _inside(base: str, full: str, rel: str, key: str, path, where: str) -> None:
    """Refuse ``full`` unless it resolves (symlinks followed) inside the folder ``base``."""
    if not inside_folder(base, full):
        real = os.path.realpath(full)
        raise InputError(f"{where}: {key!r} entry {rel!r} resolves outside the scene's folder "
                         f"(to {real}); a scene may name only files inside its own folder", path)


def _read_inside(base: str, full: str, rel: str, key: str, path, where: str, fmt, limits):
    if limits_or_default(limits).json_inside_folder:
        _inside(base, full, rel, key, path, where)  # again: a link may have changed since the scan
    return read_points(full, fmt=fmt, limits=limits)


def _points_loader(base: str, rel, fmt, path, where, key: str = "points",
                   limits: ReadLimits | None = None):
    if not isinstance(rel, str) or not rel:
        raise InputError(f"{where}: {key!r} must be a file path", path)
    if fmt is not None and fmt not in SUFFIXES:
        raise InputError(f"{where}: points_format must be one of {SUFFIXES}", path)
    full = os.path.normpath(os.path.join(base, rel))
    if not limits_or_default(limits).json_inside_folder:
        return full, functools.partial(read_points, full, fmt=fmt, limits=limits)
    if os.path.isabs(rel) or rel.startswith(("/", "\\")):
        raise InputError(f"{where}: {key!r} entry {rel!r} is an absolute path; a scene may name "
                         "only files inside its own folder", path)
    if ".." in rel.replace("\\", "/").split("/"):
        raise InputError(f"{where}: {key!r} entry {rel!r} climbs out with '..'; a scene may name "
                         "only files inside its own folder", path)
    _inside(base, full, rel, key, path, where)
    return full, functools.partial(_read_inside, base, full, rel, key, path, where, fmt, limits)


def _box_array(boxes, path, where) -> np.ndarray:
    try:
        arr = np.array(boxes, dtype=np.float64).reshape(-1, 7)
    except (TypeError, ValueError):
        raise InputError(f"{where}: boxes must hold numbers only", path) from None
    try:
        return as_boxes(arr, name=f"{where} boxes")
    except InputError as exc:
        raise InputError(exc.reason, path) from None


def _boxes(items, path, where) -> Labels:
    if not isinstance(items, list):
        raise InputError(f"{where}: 'boxes' must be a list", path)
    boxes, classes, ids, attrs = [], [], [], []
    for k, item in enumerate(items):
        w = f"{where} box {k}"
        box = _need(item, "box", path, w)
        if not isinstance(box, list) or len(box) != 7:
            raise InputError(f"{w}: 'box' must be 7 numbers [x, y, z, l, w, h, yaw]", path)
        cls = _need(item, "class", path, w)
        if not isinstance(cls, str) or not cls:
            raise InputError(f"{w}: 'class' must be a non-empty string", path)
        tid = item.get("track_id", -1)
        if tid is None:
            tid = -1
        if not isinstance(tid, int) or isinstance(tid, bool):
            raise InputError(f"{w}: 'track_id' must be an integer", path)
        a = item.get("attrs", {})
        if not isinstance(a, dict):
            raise InputError(f"{w}: 'attrs' must be an object", path)
        boxes.append(box)
        classes.append(cls)
        ids.append(tid)
        attrs.append(a)
    arr = _box_array(boxes, path, where)
    common = set.intersection(*(set(a) for a in attrs)) if attrs else set()
    out_attrs = {}
    for key in sorted(common):
        try:
            values = np.array([a[key] for a in attrs])
            if values.dtype == object:  # JSON null for NaN
                values = np.array([a[key] for a in attrs], dtype=np.float64)
        except (TypeError, ValueError):
            continue  # ragged or mixed values: not representable as one array
        out_attrs[key] = values
    return Labels(arr, classes, np.array(ids, dtype=np.int64), out_attrs)


def read_json_scene(path, data: dict | None = None, limits: ReadLimits | None = None) -> Scene:
    """A ``sane-scene`` JSON file -> Scene (points read within ``limits``)."""
    path = os.fspath(path)
    data = load_json(path) if data is None else data
    if data.get("format") != FORMAT:
        raise InputError(f"'format' must be {FORMAT!r}", path)
    if data.get("version") != VERSION:
        raise InputError(f"unsupported version {data.get('version')!r} (expected {VERSION})", path)
    scene_id = _need(data, "scene_id", path, "scene")
    frames_in = _need(data, "frames", path, "scene")
    if not isinstance(scene_id, str) or not scene_id:
        raise InputError("'scene_id' must be a non-empty string", path)
    if not isinstance(frames_in, list) or not frames_in:
        raise InputError("'frames' must be a non-empty list", path)
    base = os.path.dirname(os.path.abspath(path))
    frames = []
    for k, fr in enumerate(frames_in):
        where = f"frame {k}"
        if not isinstance(fr, dict):
            raise InputError(f"{where} must be an object", path)
        frame_id = _need(fr, "frame_id", path, where)
        if not isinstance(frame_id, (str, int)) or isinstance(frame_id, bool):
            raise InputError(f"{where}: 'frame_id' must be a string", path)
        source, loader = _points_loader(base, _need(fr, "points", path, where),
                                        fr.get("points_format"), path, where, limits=limits)
        labels = _boxes(fr.get("boxes", []), path, where)
        dontcare = fr.get("dontcare")
        if dontcare:
            if not isinstance(dontcare, list):
                raise InputError(f"{where}: 'dontcare' must be a list of [x1, y1, x2, y2]", path)
            labels.dontcare = _matrix(dontcare, (len(dontcare), 4), path, f"{where} dontcare")
        pose = fr.get("pose")
        pose = None if pose is None else _matrix(pose, (4, 4), path, f"{where} pose")
        ts = fr.get("timestamp")
        if ts is not None:
            ts = _finite_number(ts)
            if ts is None:
                raise InputError(f"{where}: 'timestamp' must be a number or null", path)
        index = fr.get("index", k)
        if not isinstance(index, int) or isinstance(index, bool):
            raise InputError(f"{where}: 'index' must be an integer", path)
        calib = None
        if fr.get("calib") is not None:
            c = fr["calib"]
            calib = Calibration(
                _matrix(_need(c, "rect_from_velo", path, f"{where} calib"), (4, 4), path,
                        f"{where} calib rect_from_velo"),
                _matrix(_need(c, "P2", path, f"{where} calib"), (3, 4), path, f"{where} calib P2"),
            )
            if "image_size" in c:
                size = _matrix(c["image_size"], (2,), path, f"{where} calib image_size")
                if np.any(size < 1) or np.any(size > 1e6):
                    raise InputError(f"{where}: calib image_size out of range", path)
                calib.image_size = (int(size[0]), int(size[1]))
        images = read_json_images(fr.get("images"), base, path, where)
        frames.append(Frame(scene_id, index, str(frame_id), loader, labels=labels, pose=pose,
                            timestamp=ts, calib=calib, source=source, images=images))
    return Scene(scene_id, LAYOUT, frames, source=path)


def read_nuscenes_boxes(path, data: dict | None = None,
                        limits: ReadLimits | None = None) -> Scene:
    """The nuScenes sample's ``boxes.json`` -> a one-frame Scene with KITTI class names."""
    path = os.fspath(path)
    data = load_json(path) if data is None else data
    base = os.path.dirname(os.path.abspath(path))
    lidar = _need(data, "lidar_file", path, "boxes.json")
    source, loader = _points_loader(base, lidar, None, path, "boxes.json", key="lidar_file",
                                    limits=limits)
    objects = _need(data, "objects", path, "boxes.json")
    if not isinstance(objects, list):
        raise InputError("'objects' must be a list", path)
    boxes, cats, npts, nradar, vel = [], [], [], [], []
    for k, obj in enumerate(objects):
        w = f"object {k}"
        box = _need(obj, "bbox_3d", path, w)
        cat = _need(obj, "category", path, w)
        if not isinstance(box, list) or len(box) != 7:
            raise InputError(f"{w}: 'bbox_3d' must be 7 numbers", path)
        if not isinstance(cat, str):
            raise InputError(f"{w}: 'category' must be a string", path)
        boxes.append(box)
        cats.append(cat)
        npts.append(obj.get("num_lidar_pts", -1))
        nradar.append(obj.get("num_radar_pts", -1))
        v = obj.get("velocity", [np.nan, np.nan])
        vel.append(v if isinstance(v, list) and len(v) == 2 else [np.nan, np.nan])
    arr = _box_array(boxes, path, "objects")
    try:
        attrs = {
            "category": np.array(cats, dtype=object),
            "num_lidar_pts": np.array(npts, dtype=np.int64),
            "num_radar_pts": np.array(nradar, dtype=np.int64),
            "velocity": np.array(vel, dtype=np.float64).reshape(-1, 2),
        }
    except (TypeError, ValueError, OverflowError):
        raise InputError("objects hold non-numeric num_lidar_pts/num_radar_pts/velocity",
                         path) from None
    labels = Labels(arr, [nuscenes_class(c) for c in cats],
                    np.full(len(cats), -1, dtype=np.int64), attrs)
    pose = None
    if "lidar2ego" in data and "ego2global" in data:
        pose = (_matrix(data["ego2global"], (4, 4), path, "ego2global")
                @ _matrix(data["lidar2ego"], (4, 4), path, "lidar2ego"))
    ts = _finite_number(data.get("timestamp"))
    scene_id = os.path.basename(base) or "nuscenes"
    frame_id = str(data.get("sample_token") or os.path.basename(source).split(".")[0])
    frame = Frame(scene_id, 0, frame_id, loader, labels=labels,
                  pose=pose, timestamp=ts, source=source)
    return Scene(scene_id, LAYOUT, [frame], source=path)


def _jsonable(value):
    """numpy values -> JSON values, NaN/inf -> null."""
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_json_scene(path, scene: Scene, points_dir=None) -> None:
    """Write ``scene`` as a ``sane-scene`` JSON file.

    With ``points_dir``, every frame's points are written there as ``FRAME_ID.bin`` (KITTI
    layout); without it, frames reference their existing ``Frame.source`` files. Paths are stored
    relative to the JSON file's folder; images outside it are copied in (``images_to_json``).
    """
    path = os.fspath(path)
    base = os.path.dirname(os.path.abspath(path))
    if points_dir is not None:
        points_dir = os.path.abspath(os.fspath(points_dir))
        os.makedirs(points_dir, exist_ok=True)
    frames = []
    for frame in scene.frames:
        if points_dir is not None:
            target = os.path.join(points_dir, f"{frame.frame_id}.bin")
            write_points(target, frame.points)
        elif frame.source:
            target = os.path.abspath(frame.source)
        else:
            raise InputError(f"frame {frame.frame_id} has no source file: pass points_dir", path)
        lab = frame.labels
        boxes = []
        for m in range(len(lab)):
            item = {"box": lab.boxes[m].tolist(), "class": lab.classes[m],
                    "track_id": int(lab.track_ids[m])}
            attrs = {k: _jsonable(v[m]) for k, v in lab.attrs.items()}
            if attrs:
                item["attrs"] = attrs
            boxes.append(item)
        out = {"frame_id": str(frame.frame_id), "points": os.path.relpath(target, base),
               "index": int(frame.index),
               "pose": None if frame.pose is None else np.asarray(frame.pose).tolist(),
               "timestamp": frame.timestamp, "boxes": boxes}
        if len(lab.dontcare):
            out["dontcare"] = np.asarray(lab.dontcare).tolist()
        if frame.calib is not None:
            out["calib"] = {"rect_from_velo": frame.calib.rect_from_velo.tolist(),
                            "P2": frame.calib.P2.tolist(),
                            "image_size": list(frame.calib.image_size)}
        if frame.images:
            out["images"] = images_to_json(frame.images, base, frame.frame_id)
        frames.append(out)
    doc = {"format": FORMAT, "version": VERSION, "scene_id": scene.scene_id, "frames": frames}
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except ValueError:
        raise InputError("scene holds NaN or inf values that JSON cannot store", path) from None
    atomic_write(path, text + "\n")
