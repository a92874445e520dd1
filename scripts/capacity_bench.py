#!/usr/bin/env python3
"""Capacity benchmark (issue 20): the load test against 1 and 2 web processes, and precompute with 1,
2 and 4 Celery worker processes, all sharing one PostgreSQL, one Redis and one S3 server.

    python scripts/capacity_bench.py                                  # the defaults below
    python scripts/capacity_bench.py --seconds 60 --annotators 50 --web 1 2 --precompute 1 2 4

S3 is a local moto server (``moto_server``, in-memory) started for the whole run on a free 127.0.0.1
port, one bucket; every process (set-up commands, gunicorn, Celery workers) stores its media there
through the ``SANE_S3_*`` settings, and each setting gets its own key prefix. ``--storage local`` keeps
the media on disk instead (the same runs, for comparison).

Web: ``scripts/load_bench.py --start --workers N`` for each N of ``--web`` (its own fresh database and
gunicorn, Redis db ``--redis-db``); throughput is the requests answered per second of the run, p95 per
endpoint as the client measured it (``points`` on S3: the API's answer and the bucket GET of its signed
URL together). Precompute: one real KITTI tracking sequence (``--sequence``, linked from ``--data``,
never copied) or, without the data, a synthetic scene of ``--frames`` frames, imported once into a
fresh database; then for each N of ``--precompute`` its results are cleared and
``manage.py precompute --wait`` is timed against ``celery worker --concurrency N`` (prefork).

Prints one JSON line: ``{"web": {"1": {...}, "2": {...}, "scaling": thr2/thr1}, "precompute": {"1":
{"wall_s", "frames_per_hour"}, ..., "scaling_2", "scaling_4"}, "storage", "cores", ...}``. Exits 1
when a load run reported errors or lost saves, or media landed on local disk under S3. Only ever talks
to 127.0.0.1; cleans up its databases, Redis db, servers and temp dirs.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from load_bench import HOST, db_command, flush_redis, free_port, local_only, run  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
BUCKET = "sane-capacity"
SEQUENCE_FILES = (("velodyne", ""), ("label_02", ".txt"), ("calib", ".txt"), ("oxts", ".txt"))


def default_data() -> Path:
    env = os.environ.get("SANE_DATA_DIR")
    return (Path(env) if env else ROOT.parent / "shared" / "data") / "kitti" / "tracking"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--storage", choices=("s3", "local"), default="s3")
    p.add_argument("--web", type=int, nargs="*", default=[1, 2], help="gunicorn worker counts (none: skip)")
    p.add_argument("--seconds", type=float, default=30.0, help="length of each load run")
    p.add_argument("--annotators", type=int, default=30)
    p.add_argument("--think", type=float, default=1.0, help="annotator think time (load_bench --think)")
    p.add_argument("--precompute", type=int, nargs="*", default=[1, 2, 4],
                   help="Celery worker process counts (none: skip)")
    p.add_argument("--data", type=Path, default=default_data(), help="a KITTI tracking folder")
    p.add_argument("--sequence", default="0000", help="the KITTI tracking sequence precompute is timed on")
    p.add_argument("--frames", type=int, default=12, help="frames of the synthetic scene (no real data)")
    p.add_argument("--synthetic", action="store_true", help="time precompute on a synthetic scene")
    p.add_argument("--postgres", default=f"postgres://postgres@{HOST}:5432")
    p.add_argument("--redis-db", type=int, default=14, help="the Redis db number (flushed)")
    p.add_argument("--json", type=Path, help="also write the JSON line to this file")
    args = p.parse_args(argv)
    local_only(args.postgres, "--postgres")
    if any(n < 1 or n > 32 for n in [*args.web, *args.precompute]):
        p.error("--web and --precompute take process counts from 1 to 32")
    if not args.synthetic and not (args.data / "training" / "velodyne" / args.sequence).is_dir():
        args.synthetic = True  # no real data here: the synthetic scene stands in
    return args


# --- the shared S3 server -------------------------------------------------------------------------

class S3Server:
    """``moto_server`` on a free 127.0.0.1 port (its own process, in-memory), with one bucket."""

    def __init__(self, log_dir: str):
        self.port = free_port()
        self.url = f"http://{HOST}:{self.port}"
        self.log = open(Path(log_dir) / "moto.log", "w")
        self.proc = subprocess.Popen([str(Path(PY).with_name("moto_server")), "-H", HOST, "-p", str(self.port)],
                                     stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        end = time.monotonic() + 30
        while True:
            if self.proc.poll() is not None or time.monotonic() > end:
                raise SystemExit(f"capacity_bench: moto_server did not start (see {self.log.name})")
            try:
                urllib.request.urlopen(self.url + "/moto-api/", timeout=1).close()
                break
            except (urllib.error.URLError, OSError):
                time.sleep(0.2)
        self.client().create_bucket(Bucket=BUCKET)

    def env(self, prefix: str) -> dict:
        return {"SANE_S3_BUCKET": BUCKET, "SANE_S3_ENDPOINT_URL": self.url, "SANE_S3_REGION": "us-east-1",
                "SANE_S3_PREFIX": prefix, "AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing"}

    def client(self):
        import boto3

        return boto3.client("s3", endpoint_url=self.url, region_name="us-east-1",
                            aws_access_key_id="testing", aws_secret_access_key="testing")

    def keys(self, prefix: str) -> list[str]:
        pages = self.client().get_paginator("list_objects_v2").paginate(Bucket=BUCKET, Prefix=prefix + "/")
        return [o["Key"] for page in pages for o in page.get("Contents", [])]

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=15)
        self.log.close()


def storage_env(s3: S3Server | None, prefix: str, tmp: str) -> dict:
    """What a setting's processes store their media with (S3 under ``prefix``, or a local folder)."""
    media = Path(tmp) / f"media-{prefix}"
    media.mkdir(parents=True, exist_ok=True)
    env = {"MEDIA_ROOT": str(media)}
    if s3 is not None:
        env.update(s3.env(prefix))
    return env


def clean_env() -> dict:
    """This process's environment without any storage, database or broker settings of its own."""
    drop = ("SANE_S3_", "AWS_", "DATABASE_URL", "CELERY_", "REDIS_URL", "MEDIA_ROOT")
    return {k: v for k, v in os.environ.items() if not k.startswith(drop)}


def local_files(folder: Path) -> list[str]:
    return sorted(str(p) for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else []


# --- web: the load test ---------------------------------------------------------------------------

def summarize_web(raw: dict) -> dict:
    """Throughput (requests answered per second) and p95 per endpoint of one load_bench JSON line."""
    seconds = max(float(raw["seconds"]), 1e-9)
    endpoints = raw["endpoints"]
    total = sum(e["n"] for name, e in endpoints.items() if not name.endswith("_bucket"))  # the web's answers
    return {"throughput_rps": round(total / seconds, 2), "requests": total, "seconds": raw["seconds"],
            "p95_ms": {name: e["p95_ms"] for name, e in endpoints.items()},
            "p50_ms": {name: e["p50_ms"] for name, e in endpoints.items()},
            "rps": {name: round(e["n"] / seconds, 2) for name, e in endpoints.items()},
            "errors": raw["errors"], "lost_saves": raw["lost_saves"], "error_examples": raw["error_examples"][:3]}


def web_runs(args, s3: S3Server | None, tmp: str) -> tuple[dict, bool]:
    out, ok = {}, True
    for n in args.web:
        prefix = f"web-{n}"
        env = {**clean_env(), **storage_env(s3, prefix, tmp), "OMP_NUM_THREADS": "1"}
        result = Path(tmp) / f"web-{n}.json"
        res = subprocess.run([PY, "scripts/load_bench.py", "--start", "--workers", str(n),
                              "--annotators", str(args.annotators), "--seconds", str(args.seconds),
                              "--think", str(args.think), "--postgres", args.postgres,
                              "--redis-db", str(args.redis_db), "--json", str(result)],
                             cwd=ROOT, env=env, capture_output=True, text=True, timeout=args.seconds + 1800)
        if not result.exists():
            raise SystemExit(f"capacity_bench: load_bench --workers {n} failed ({res.returncode}):\n"
                             f"{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
        out[str(n)] = summarize_web(json.loads(result.read_text()))
        print(f"capacity_bench: web {n}: {json.dumps(out[str(n)])}", file=sys.stderr, flush=True)
        ok = ok and res.returncode == 0
        if s3 is not None:
            out[str(n)]["bucket_keys"] = len(s3.keys(prefix))
    return out, ok


# --- precompute: 1, 2, 4 worker processes ---------------------------------------------------------

def link_sequence(data: Path, sequence: str, tmp: str) -> Path:
    """A KITTI tracking folder holding only ``sequence``: links to the data, never copies."""
    root = Path(tmp) / "kitti" / "training"
    for sub, ext in SEQUENCE_FILES:
        (root / sub).mkdir(parents=True, exist_ok=True)
        (root / sub / f"{sequence}{ext}").symlink_to(data / "training" / sub / f"{sequence}{ext}")
    return root


def start_worker(n: int, env: dict, log: Path, timeout: float = 120.0) -> subprocess.Popen:
    fh = open(log, "w")
    proc = subprocess.Popen([PY, "-m", "celery", "-A", "sane_platform", "worker", "--pool=prefork",
                             f"--concurrency={n}", "-n", f"capacity{n}-{os.getpid()}@%h", "--without-gossip",
                             "--without-mingle", "--loglevel=INFO"],
                            cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    end = time.monotonic() + timeout
    while "ready." not in log.read_text():
        if proc.poll() is not None or time.monotonic() > end:
            stop(proc)
            raise SystemExit(f"capacity_bench: worker -c {n} did not start:\n{log.read_text()[-3000:]}")
        time.sleep(0.3)
    time.sleep(1.0 + 0.25 * n)  # its child processes fork and import after "ready."
    return proc


def stop(proc: subprocess.Popen | None):
    if proc is not None and proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


CLEAR = ("import django; django.setup(); from tasks.models import PrecomputeRun, Proposal, Scene; "
         "s = Scene.objects.get(); PrecomputeRun.objects.filter(scene=s).delete(); "
         "Proposal.objects.filter(frame__scene=s).delete(); print(s.pk, s.frame_count)")


def precompute_runs(args, s3: S3Server | None, tmp: str) -> dict:
    database = f"sane_capacity_{os.getpid()}"
    database_url = f"{args.postgres.rstrip('/')}/{database}"
    broker = f"redis://{HOST}:6379/{args.redis_db}"
    env = {**clean_env(), **storage_env(s3, "precompute", tmp), "DATABASE_URL": database_url,
           "SANE_VAR_DIR": tmp, "SECRET_KEY": secrets.token_urlsafe(50), "OMP_NUM_THREADS": "1",
           "DJANGO_SETTINGS_MODULE": "sane_platform.settings"}
    db_command(database_url, f'CREATE DATABASE "{database}"')
    try:
        run([PY, "manage.py", "migrate", "--noinput"], env, "migrate")
        if args.synthetic:
            source = ["--synthetic", "1", "--synthetic-frames", str(args.frames)]
        else:
            source = [str(link_sequence(args.data, args.sequence, tmp))]
        run([PY, "manage.py", "import_scenes", "--project", "capacity", *source], env, "import_scenes")
        out: dict = {"scene": "synthetic" if args.synthetic else f"kitti-tracking-{args.sequence}"}
        wenv = {**env, "CELERY_BROKER_URL": broker, "REDIS_URL": broker}
        for n in args.precompute:
            flush_redis(args.redis_db)
            pk, frames = run([PY, "-c", CLEAR], env, "clear the results").split()
            worker = start_worker(n, wenv, Path(tmp) / f"worker-{n}.log")
            try:
                started = time.perf_counter()
                run([PY, "manage.py", "precompute", "--scene", pk, "--wait"], wenv, f"precompute, {n} workers")
                wall = time.perf_counter() - started
            finally:
                stop(worker)
            out["frames"] = int(frames)
            out[str(n)] = {"wall_s": round(wall, 2), "frames_per_hour": round(int(frames) / wall * 3600, 1)}
            print(f"capacity_bench: precompute {n}: {json.dumps(out[str(n)])}", file=sys.stderr, flush=True)
        for n in args.precompute:
            if n != 1 and "1" in out:
                out[f"scaling_{n}"] = round(out[str(n)]["frames_per_hour"] / out["1"]["frames_per_hour"], 3)
        if s3 is not None:
            out["bucket_keys"] = len(s3.keys("precompute"))
        return out
    finally:
        flush_redis(args.redis_db)
        db_command(database_url, f'DROP DATABASE IF EXISTS "{database}" WITH (FORCE)')


def main(argv=None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a terminated run still cleans up
    tmp = tempfile.mkdtemp(prefix="sane-capacity-")
    s3 = None
    try:
        s3 = S3Server(tmp) if args.storage == "s3" else None
        web, web_ok = web_runs(args, s3, tmp) if args.web else ({}, True)
        if "1" in web and "2" in web:
            web["scaling"] = round(web["2"]["throughput_rps"] / max(web["1"]["throughput_rps"], 1e-9), 3)
        pre = precompute_runs(args, s3, tmp) if args.precompute else {}
        stray = [f for d in Path(tmp).glob("media-*") for f in local_files(d)] if s3 is not None else []
        out = {"web": web, "precompute": pre, "storage": args.storage, "cores": os.cpu_count(),
               "annotators": args.annotators, "seconds": args.seconds, "think_s": args.think,
               "local_media_files": len(stray)}
        line = json.dumps(out)
        print(line, flush=True)
        if args.json:
            args.json.write_text(line + "\n")
        return 0 if web_ok and not stray else 1
    finally:
        if s3 is not None:
            s3.stop()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
