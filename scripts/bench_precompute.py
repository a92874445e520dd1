"""Precompute wall time of one real scene with N Celery worker processes (PostgreSQL + Redis).

    python scripts/bench_precompute.py --data ../shared/data/kitti/tracking --scene 0000 --workers 1 2

Uses a scratch database ``sane_bench`` and Redis db 14; prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--scene", default="0000", help="scene name to time")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--db", default="postgres://postgres@127.0.0.1:5432/sane_bench")
    ap.add_argument("--broker", default="redis://127.0.0.1:6379/14")
    args = ap.parse_args()
    media = tempfile.mkdtemp(prefix="sane-bench-media-")
    env = {**os.environ, "DATABASE_URL": args.db, "CELERY_BROKER_URL": args.broker, "REDIS_URL": args.broker,
           "MEDIA_ROOT": media, "DJANGO_SETTINGS_MODULE": "sane_platform.settings", "OMP_NUM_THREADS": "1"}
    admin = args.db.rsplit("/", 1)[0] + "/postgres"
    dbname = args.db.rsplit("/", 1)[1]
    subprocess.run(["psql", admin, "-qc", f"DROP DATABASE IF EXISTS {dbname}"], check=True)
    subprocess.run(["psql", admin, "-qc", f"CREATE DATABASE {dbname}"], check=True)
    manage = [sys.executable, "manage.py"]
    subprocess.run(manage + ["migrate", "-v0"], cwd=ROOT, env=env, check=True)
    subprocess.run(manage + ["import_scenes", "--project", "bench", args.data, "-v0"], cwd=ROOT, env=env, check=True)
    out = {"data": args.data, "scene": args.scene, "runs": {}}
    for n in args.workers:
        subprocess.run(["redis-cli", "-u", args.broker, "flushdb"], check=True, capture_output=True)
        code = ("import django;django.setup();from tasks.models import *;"
                f"s=Scene.objects.get(name={args.scene!r});PrecomputeRun.objects.filter(scene=s).delete();"
                "Proposal.objects.filter(frame__scene=s).delete();print(s.pk, s.frame_count)")
        pk, frames = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                                    capture_output=True, text=True).stdout.split()
        worker = subprocess.Popen([sys.executable, "-m", "celery", "-A", "sane_platform", "worker", "-c", str(n),
                                   "--pool=prefork", "-n", f"bench{n}@%h", "--loglevel=WARNING"],
                                  cwd=ROOT, env=env, start_new_session=True)
        time.sleep(6)  # let the worker processes start before the clock runs
        t0 = time.perf_counter()
        subprocess.run(manage + ["precompute", "--scene", pk, "--wait"], cwd=ROOT, env=env, check=True,
                       capture_output=True)
        wall = time.perf_counter() - t0
        os.killpg(worker.pid, 15)
        worker.wait(timeout=60)
        out["runs"][f"workers_{n}"] = {"frames": int(frames), "wall_s": round(wall, 2),
                                       "s_per_frame": round(wall / int(frames), 3)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
