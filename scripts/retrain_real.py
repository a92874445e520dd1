"""Issue 19's real-data run: models retrained with newly accepted frames against the ones they replace.

    python scripts/retrain_real.py --before A.pt [B.pt ...] --after C.pt [D.pt ...] \\
        --data ../shared/data/kitti/object

The models are files of ``python -m sane.segmentation.train`` (each header holds its command), one
per seed: ``--before`` trained without the newly accepted frames, ``--after`` with them. None may
have trained on a ``--data`` folder (checked against the headers). One JSON line per step: each
model's scores on the ``--data`` frames (``heldback.score_model``: geometric, learned, hybrid),
then the before side judged against the geometric segmenter (what a project starts from) and the
after side judged against the before side (its seeds' mean as deployed) (``promotion.judge``), the decision the
platform's training job makes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from sane.bench.heldback import score_model
from sane.io import load_dataset
from sane.segmentation import promotion
from sane.segmentation.modelfile import file_version, load_model


def _frames(dirs):
    return [frame for d in dirs for scene in load_dataset(d) for frame in scene.frames]


def _trained_on(path: str, held: list[str]) -> dict:
    meta = load_model(path)[1].get("meta", {})
    folders = [os.path.realpath(d) for d in meta.get("data", [])]
    clash = [d for d in held if os.path.realpath(d) in folders]
    if clash:
        raise SystemExit(f"error: {path} was trained on {clash[0]}, which this run holds back")
    return {"data": meta.get("data", []), "real_frames": meta.get("real_frames"),
            "synthetic_frames": meta.get("synthetic_frames"), "seed": meta.get("seed"),
            "steps": meta.get("steps"), "command": meta.get("command")}


def _emit(record: dict) -> None:
    print(json.dumps(record, sort_keys=True), flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--before", nargs="+", required=True, metavar="MODEL")
    p.add_argument("--after", nargs="+", required=True, metavar="MODEL")
    p.add_argument("--data", nargs="+", required=True, metavar="DIR", help="held-back frames (labelled)")
    p.add_argument("--min-margin", type=float, default=0.01)
    args = p.parse_args(argv)
    frames = _frames(args.data)
    raws = {}
    for side in ("before", "after"):
        for path in getattr(args, side):
            raws[path] = score_model(frames, path)
            _emit({"step": "score", "side": side, "model": path, "version": file_version(path)[:16],
                   "trained_on": _trained_on(path, args.data), "frames": len(frames), "scores": raws[path]})
    before = [raws[m] for m in args.before]
    geometric = {k: before[0]["geometric"][k] for k in promotion.KEYS}
    first = promotion.judge(geometric, before, min_margin=args.min_margin)
    _emit({"step": "before vs geometric", **first.to_dict()})
    current = dict(first.decision.candidate)  # the before seeds' mean, as deployed
    current_spread = promotion.run_spread(first.deployed)
    second = promotion.judge(current, [raws[m] for m in args.after], current_spread=current_spread,
                             min_margin=args.min_margin)
    _emit({"step": "after vs before", "current": current,
           "current_spread": current_spread, **second.to_dict()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
