"""``python -m sane.inspect DIR``: one JSON line summarising a data folder (its layout detected).

Keys: layout, scenes, frames (frames with a point cloud), points {min, median, max} (points per
frame), boxes_by_class {CLASS: count} (DontCare excluded), dontcare (DontCare regions),
points_in_box {min, median} (LiDAR points inside each reference box), plus path, scene_ids,
has_poses and empty_boxes (reference boxes holding no point).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from sane.boxes import points_in_boxes
from sane.errors import SaneError
from sane.io.layouts import detect_layout, load_dataset


def _stats(values, keys) -> dict:
    a = np.asarray(values, dtype=np.float64)
    if not a.size:
        return {k: None for k in keys}
    out = {"min": int(a.min()), "median": float(np.median(a)), "max": int(a.max())}
    return {k: out[k] for k in keys}


def inspect(path) -> dict:
    """The summary of one data folder as a dict (points are loaded one frame at a time)."""
    layout, _ = detect_layout(path)
    scenes = load_dataset(path)
    counts, in_box, by_class = [], [], {}
    dontcare = 0
    for scene in scenes:
        for frame in scene.frames:
            pts = frame.points
            counts.append(pts.shape[0])
            labels = frame.labels
            dontcare += int(len(labels.dontcare))
            for cls in labels.classes:
                by_class[cls] = by_class.get(cls, 0) + 1
            if len(labels):
                in_box.extend(points_in_boxes(pts[:, :3], labels.boxes).sum(axis=0).tolist())
            frame.drop_points()
    return {
        "layout": layout,
        "scenes": len(scenes),
        "frames": len(counts),
        "points": _stats(counts, ("min", "median", "max")),
        "boxes_by_class": dict(sorted(by_class.items())),
        "dontcare": dontcare,
        "points_in_box": _stats(in_box, ("min", "median")),
        "path": str(path),
        "scene_ids": [s.scene_id for s in scenes],
        "has_poses": bool(scenes) and all(s.has_poses for s in scenes),
        "empty_boxes": int(sum(1 for c in in_box if c == 0)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sane.inspect",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("dir", metavar="DIR",
                        help="a data folder (KITTI object / tracking / raw, JSON scene)")
    args = parser.parse_args(argv)
    try:
        summary = inspect(args.dir)
    except SaneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
