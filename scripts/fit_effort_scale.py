"""Fit the effort model's one time scale: the skilled baseline's seconds per object, pooled over the
objects of every real folder given, made the paper's 29.00 s (Table 1). Prints one JSON line with
each folder's model seconds and the scale; ``sane.effort.paper.TIME_SCALE`` holds the value.

    python scripts/fit_effort_scale.py ../shared/data/kitti/object ../shared/data/kitti/tracking ...
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from sane.effort.paper import fit_time_scale
from sane.effort.run import effort_records
from sane.io import load_dataset


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", help="labelled data folders (any supported layout)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    seconds, folders = [], {}
    for folder in args.folders:
        records, _ = effort_records(load_dataset(folder), ["baseline"], profile="skilled", seed=args.seed)
        mine = [r["seconds"] for r in records]
        folders[folder] = {"objects": len(mine), "seconds_per_object": round(float(np.mean(mine)), 4)}
        seconds += mine
    pooled = float(np.mean(seconds))
    print(json.dumps({"folders": folders, "objects": len(seconds), "seconds_per_object": round(pooled, 4),
                      "time_scale": round(fit_time_scale(pooled), 4)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
