#!/usr/bin/env python3
"""The Django side of scripts/load_bench.py, run by it as a subprocess against the benchmark's database.

    python scripts/load_bench_setup.py setup --scene ID --annotators 50   # prints one JSON object
    python scripts/load_bench_setup.py verify < acknowledged.json          # prints one JSON object

``setup`` makes one task over the scene's frames and one assignment (its own built-in worker) per
annotator, and prints each assignment's id and signed capability, and per frame the clicks a worker
makes (a point inside each reference box, above its bottom + 0.3 m, nearest its centre in BEV, as the
one-click benchmark clicks). The workers never see reference boxes over the API.

``verify`` reads ``{"saves": [[assignment_id, box_uid, version], ...]}`` (every save the server
acknowledged) and answers which are missing from the database or older there.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("DJANGO_SETTINGS_MODULE", "sane_platform.settings")


def setup(scene_id: int, annotators: int) -> dict:
    import numpy as np

    from sane.boxes import points_in_box
    from tasks.actions.frames import load_frame_points
    from tasks.capability import sign_token
    from tasks.models import AnnotationTask, Assignment, ReferenceBox, Scene
    from workers.models import Worker

    scene = Scene.objects.get(pk=scene_id)
    frames = list(scene.frames.order_by("index"))
    task, _ = AnnotationTask.objects.get_or_create(scene=scene, frame_start=frames[0].index,
                                                   frame_end=frames[-1].index,
                                                   defaults={"gold_frames": [], "assignments_wanted": annotators})
    rows = []
    for i in range(annotators):
        worker = Worker.objects.get_or_create(backend="builtin", external_id=f"load-bench-{i:03d}")[0]
        a = Assignment.objects.create(task=task, annotator=worker.annotator, tool_config="all")
        rows.append({"id": a.pk, "capability": sign_token(a.token)})
    clicks = {}
    for frame in frames:
        points = load_frame_points(frame)[:, :3].astype(np.float64)
        out = []
        for ref in ReferenceBox.objects.filter(frame=frame).order_by("id"):
            box = ref.as_array()
            inside = points_in_box(points, box) & (points[:, 2] > box[2] - box[5] / 2 + 0.3)
            if int(inside.sum()) < 10:
                continue
            cand = points[inside]
            best = cand[np.argmin(np.hypot(*(cand[:, :2] - box[:2]).T))]
            out.append({"click": [float(v) for v in best], "class_name": ref.class_name})
        clicks[str(frame.index)] = out
    return {"scene": scene.pk, "frames": [f.index for f in frames], "assignments": rows, "clicks": clicks}


def verify(saves: list) -> dict:
    from tasks.models import Box

    want: dict[tuple[int, str], int] = {}
    for aid, uid, version in saves:
        key = (int(aid), str(uid))
        want[key] = max(want.get(key, 0), int(version))
    have = {(a, str(u)): v for a, u, v in Box.objects.filter(assignment_id__in={k[0] for k in want})
            .values_list("assignment_id", "uid", "version")}
    lost = [[a, u, v, have.get((a, u))] for (a, u), v in want.items() if have.get((a, u), 0) < v]
    return {"checked_boxes": len(want), "lost": len(lost), "lost_examples": lost[:10],
            "boxes_in_db": len(have)}


def main(argv=None) -> int:
    import argparse

    import django

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("setup")
    s.add_argument("--scene", type=int, required=True)
    s.add_argument("--annotators", type=int, default=50)
    sub.add_parser("verify")
    args = p.parse_args(argv)
    django.setup()
    if args.cmd == "setup":
        out = setup(args.scene, args.annotators)
    else:
        out = verify(json.load(sys.stdin)["saves"])
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
