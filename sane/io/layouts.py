"""Data folders -> scenes: the layout is detected, points load lazily (``Frame.load_points``).

``DIR`` is looked at as it is, then as ``DIR/training``; the first layout that matches wins:

- ``kitti-tracking``: ``velodyne/SSSS/*.bin`` (+ ``label_02/SSSS.txt``, ``calib/SSSS.txt``,
  ``oxts/SSSS.txt``, ``image_02/SSSS/NNNNNN.png``): one scene per sequence SSSS; a frame wherever
  a point cloud exists, its ``index`` the KITTI frame number, timestamp 0.1 s x frame, pose from
  oxts (LiDAR frame, world = the first IMU pose);
- ``kitti-object``: ``velodyne/*.bin`` (+ ``label_2``, ``calib``, ``image_2/*.png``): ONE scene of
  independent frames in name order, no poses, named after the folder holding ``velodyne``
  (``PARENT_training`` when that folder is ``training`` / ``testing``);
- ``kitti-raw``: ``velodyne_points/data/*.bin`` (+ ``tracklet_labels.xml``, ``oxts/data``,
  ``calib_*.txt`` here or in the parent), in ``DIR`` or in its child folders (a date folder of
  drives): one scene per drive, frame index = frame number;
- ``json``: a ``.json`` file, or the ``sane-scene`` / nuScenes ``boxes.json`` files in ``DIR``;
- ``points``: point files of any ``sane.io.pointcloud.SUFFIXES`` format (``.las``/``.laz`` as a
  sensor tool records them, ``.pcd``, ``.bin``, ``.npy``) directly in ``DIR``: ONE scene named after
  the folder, a frame per file in name order (frame id: the name without its suffix), no labels,
  poses or timestamps.

A KITTI camera-2 image present beside a frame with a calibration becomes ``Frame.images`` (camera 2
of the calib, sized from the file), checked at read time (``sane.io.images.check_image``).
Labels and calibrations are read eagerly (small); a folder with labels for some frames must have
them for all. Point files are read with the ``ReadLimits`` given (default ``ReadLimits()``: at most
2,000,000 points and 200 MiB per file), checked before a file is read whole. Anything unrecognised
raises ``InputError`` naming the folder and what was looked for.
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
from pathlib import Path

from sane.errors import InputError
from sane.io import json_scene
from sane.io.files import text_lines
from sane.io.images import kitti_object_image, kitti_tracking_image
from sane.io.kitti import (
    frame_number,
    read_kitti_calib,
    read_kitti_object_labels,
    read_kitti_raw_calib,
    read_kitti_tracking_labels,
    read_rt,
    velo_from_imu,
)
from sane.io.limits import ReadLimits
from sane.io.oxts import imu_to_lidar_poses, oxts_to_imu_poses, read_oxts, read_raw_oxts
from sane.io.pointcloud import SUFFIXES, read_points, suffix_of
from sane.io.tracklets import read_tracklets
from sane.scene import Frame, Labels, Scene

LAYOUTS = ("kitti-object", "kitti-tracking", "kitti-raw", "json", "points")
TRACKING_DT = 0.1  # seconds between KITTI frames (10 Hz)

LOOKED_FOR = (
    "velodyne/SSSS/*.bin (KITTI tracking), velodyne/*.bin (KITTI object), "
    "velodyne_points/data/*.bin (KITTI raw), *.json (sane-scene or nuScenes boxes.json), "
    f"point files ({', '.join(SUFFIXES)}), in the folder and in its training/ child"
)


def _bins(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.bin") if p.is_file()) if folder.is_dir() else []


def _is_tracking(root: Path) -> bool:
    velo = root / "velodyne"
    return velo.is_dir() and any(_bins(d) for d in velo.iterdir() if d.is_dir())


def _raw_drives(root: Path) -> list[Path]:
    if _bins(root / "velodyne_points" / "data"):
        return [root]
    if not root.is_dir():
        return []
    return sorted(d for d in root.iterdir()
                  if d.is_dir() and _bins(d / "velodyne_points" / "data"))


def _point_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and suffix_of(p)) \
        if folder.is_dir() else []


def _json_files(root: Path) -> list[Path]:
    out = []
    for p in sorted(root.glob("*.json")):
        if p.is_file():
            try:
                if json_scene.kind_of(json_scene.load_json(p)):
                    out.append(p)
            except InputError:
                continue  # some other JSON file
    return out


def detect_layout(path) -> tuple[str, Path]:
    """(layout name, the folder or file it was found in)."""
    p = Path(os.fspath(path))
    if p.is_file():
        if p.suffix.lower() == ".json":
            return "json", p
        raise InputError("not a data folder (a file; only .json scene files are read directly, and a "
                         "folder of point files as one scene)", p)
    if not p.is_dir():
        raise InputError("data folder not found", p)
    for root in (p, p / "training"):
        if not root.is_dir():
            continue
        if _is_tracking(root):
            return "kitti-tracking", root
        if _bins(root / "velodyne"):
            return "kitti-object", root
        if _raw_drives(root):
            return "kitti-raw", root
        if _json_files(root):
            return "json", root
        if _point_files(root):
            return "points", root
    raise InputError(f"no supported data layout found; looked for {LOOKED_FOR}", p)


def load_dataset(path, limits: ReadLimits | None = None) -> list[Scene]:
    """Every scene of a data folder (or a JSON scene file), its layout detected.

    ``limits``: the most points per frame and bytes per point file (default ``ReadLimits()``).
    """
    layout, root = detect_layout(path)
    if layout == "kitti-tracking":
        return load_kitti_tracking(root, limits)
    if layout == "kitti-object":
        return [load_kitti_object(root, limits)]
    if layout == "kitti-raw":
        return [load_kitti_raw(d, limits) for d in _raw_drives(root)]
    if layout == "points":
        return [load_point_folder(root, limits)]
    if root.is_file():
        return [json_scene.read_json(root, limits)]
    return [json_scene.read_json(p, limits) for p in _json_files(root)]


def _loader(path: Path, limits: ReadLimits | None = None):
    return functools.partial(read_points, str(path), limits=limits)


def load_kitti_object(root, limits: ReadLimits | None = None) -> Scene:
    root = Path(root)
    bins = _bins(root / "velodyne")
    if not bins:
        raise InputError("no velodyne/*.bin point clouds", root)
    name = root.name
    if name in ("training", "testing") and root.parent.name:
        name = f"{root.parent.name}_{name}"
    label_dir, calib_dir = root / "label_2", root / "calib"
    if label_dir.is_dir() and not calib_dir.is_dir():
        raise InputError("label_2/ needs calib/ to convert the boxes", root)
    frames = []
    for k, b in enumerate(bins):
        stem = b.name[: -len(".bin")]
        calib = labels = None
        if calib_dir.is_dir():
            calib = read_kitti_calib(_must(calib_dir / f"{stem}.txt", "calibration file"))
        if label_dir.is_dir():
            labels = read_kitti_object_labels(_must(label_dir / f"{stem}.txt", "label file"), calib)
        frames.append(Frame(name, k, stem, _loader(b, limits), labels=labels or Labels.empty(),
                            calib=calib, source=str(b),
                            images=_images(kitti_object_image(root, stem, calib))))
    return Scene(name, "kitti-object", frames, source=str(root))


def load_point_folder(root, limits: ReadLimits | None = None) -> Scene:
    """Layout ``points``: a frame per point file of ``root``, in name order, nothing else."""
    root = Path(root)
    files = _point_files(root)
    if not files:
        raise InputError(f"no point files ({', '.join(SUFFIXES)})", root)
    frames, seen = [], {}
    for k, f in enumerate(files):
        frame_id = f.name[: -len(suffix_of(f))]
        if frame_id in seen:
            raise InputError(f"two point files for frame {frame_id!r}: {seen[frame_id]} and {f.name}",
                             root)
        seen[frame_id] = f.name
        frames.append(Frame(root.name, k, frame_id, _loader(f, limits), labels=Labels.empty(),
                            source=str(f)))
    return Scene(root.name, "points", frames, source=str(root))


def _must(path: Path, what: str) -> Path:
    if not path.is_file():
        raise InputError(f"missing {what}", path)
    return path


def load_kitti_tracking(root, limits: ReadLimits | None = None) -> list[Scene]:
    root = Path(root)
    seqs = sorted(d for d in (root / "velodyne").iterdir() if d.is_dir() and _bins(d))
    return [_tracking_scene(root, d.name, limits) for d in seqs]


def _tracking_scene(root: Path, seq: str, limits: ReadLimits | None = None) -> Scene:
    bins = _bins(root / "velodyne" / seq)
    numbered = sorted((frame_number(b), b) for b in bins)
    label_path = root / "label_02" / f"{seq}.txt"
    calib_path = root / "calib" / f"{seq}.txt"
    oxts_path = root / "oxts" / f"{seq}.txt"
    calib = None
    if calib_path.is_file():
        calib = read_kitti_calib(calib_path)
    elif label_path.is_file() or oxts_path.is_file():
        raise InputError("missing calibration file (needed by labels / oxts)", calib_path)
    labels = read_kitti_tracking_labels(label_path, calib) if label_path.is_file() else {}
    poses = None
    if oxts_path.is_file():
        oxts = read_oxts(oxts_path)
        last = numbered[-1][0]
        if last >= oxts.shape[0]:
            raise InputError(f"oxts has {oxts.shape[0]} records, frame {last} needs more",
                             oxts_path)
        poses = imu_to_lidar_poses(oxts_to_imu_poses(oxts), velo_from_imu(calib, calib_path))
    frames = [
        Frame(seq, n, b.name[: -len(".bin")], _loader(b, limits),
              labels=labels.get(n, Labels.empty()),
              pose=None if poses is None else poses[n], timestamp=TRACKING_DT * n, calib=calib,
              source=str(b), images=_images(kitti_tracking_image(root, seq, b.stem, calib)))
        for n, b in numbered
    ]
    return Scene(seq, "kitti-tracking", frames, source=str(root))


def _images(image):
    return [] if image is None else [image]


def _find(drive: Path, name: str) -> Path | None:
    for folder in (drive, drive.parent):
        if (folder / name).is_file():
            return folder / name
    return None


def _raw_timestamps(path: Path) -> dict[int, float]:
    """``velodyne_points/timestamps.txt`` -> {frame: seconds since the first line}."""
    stamps = []
    for lineno, line in text_lines(path):
        day, _, clock = line.partition(" ")
        whole, _, frac = clock.partition(".")
        try:
            t = _dt.datetime.strptime(f"{day} {whole}", "%Y-%m-%d %H:%M:%S")
            secs = t.replace(tzinfo=_dt.UTC).timestamp() + float(f"0.{frac or 0}")
        except ValueError:
            raise InputError(f"line {lineno}: not a timestamp: {line[:40]!r}", path) from None
        stamps.append(secs)
    return {k: s - stamps[0] for k, s in enumerate(stamps)}


def load_kitti_raw(drive, limits: ReadLimits | None = None) -> Scene:
    drive = Path(drive)
    name = drive.name
    bins = _bins(drive / "velodyne_points" / "data")
    numbered = sorted((frame_number(b), b) for b in bins)
    xml = drive / "tracklet_labels.xml"
    labels = read_tracklets(xml) if xml.is_file() else {}
    v2c, c2c = _find(drive, "calib_velo_to_cam.txt"), _find(drive, "calib_cam_to_cam.txt")
    i2v = _find(drive, "calib_imu_to_velo.txt")
    calib = read_kitti_raw_calib(v2c, c2c, i2v) if v2c and c2c else None
    poses = None
    if (drive / "oxts" / "data").is_dir():
        if i2v is None:
            raise InputError("oxts/ needs calib_imu_to_velo.txt (here or in the parent)", drive)
        tr = read_rt(i2v)
        oxts, oxts_frames = read_raw_oxts(drive / "oxts" / "data")
        world = imu_to_lidar_poses(oxts_to_imu_poses(oxts), tr)
        poses = dict(zip(oxts_frames, world))
        missing = [n for n, _ in numbered if n not in poses]
        if missing:
            raise InputError(f"no oxts record for frame {missing[0]}", drive / "oxts" / "data")
    ts_path = drive / "velodyne_points" / "timestamps.txt"
    stamps = _raw_timestamps(ts_path) if ts_path.is_file() else {}
    frames = [
        Frame(name, n, b.name[: -len(".bin")], _loader(b, limits),
              labels=labels.get(n, Labels.empty()),
              pose=None if poses is None else poses[n],
              timestamp=stamps.get(n, TRACKING_DT * n), calib=calib, source=str(b))
        for n, b in numbered
    ]
    return Scene(name, "kitti-raw", frames, source=str(drive))
