#!/usr/bin/env python3
"""Load benchmark: N concurrent annotators against a local gunicorn + PostgreSQL + Redis.

    python scripts/load_bench.py --start                       # its own gunicorn, db and redis db
    python scripts/load_bench.py --server http://127.0.0.1:8000 --database-url postgres://postgres@127.0.0.1:5432/sane

``--start`` creates a fresh PostgreSQL database (``sane_load_<pid>``), flushes Redis db ``--redis-db``
(14), migrates, imports one synthetic scene (``import_scenes --synthetic 1 --synthetic-frames 6``),
precomputes it (in-process: no Celery worker is needed), makes one assignment per annotator
(``scripts/load_bench_setup.py``) and starts ``gunicorn -w 3`` on a free 127.0.0.1 port with the API's
rate limits switched off (``SANE_RATE_*=""``), so the benchmark measures the server, not the limiter.
``--server`` uses a running server instead: the project is set up in ``--database-url`` (the server's
database; this process's SECRET_KEY and SANE_VAR_DIR must be the server's), and its rate limits stay
on: a 429 is waited out (Retry-After) and counted under ``throttled``, not as an error.

Each annotator (a thread, urllib, its own capability header) loops over its frames: GET the
assignment once, then per frame GET its points (on S3 the API's signed URL and the bucket's answer
to it, timed together and the bucket GET alone as ``points_bucket``), one-click a point inside an object (the setup step
picked the points from the reference boxes; workers never see them over the API), create the box
through ``sync/``, nudge it twice through ``sync/`` (with the frame's view event), carry the frame's
boxes to the next one (``track/``) and create the carried boxes there through ``sync/``. Between
actions it thinks ``--think`` seconds (jittered ±50 %). It stops at ``--seconds`` (60) or after
``--iterations`` frames.

Prints one JSON line at the end: ``annotators``, ``seconds``, ``endpoints`` ({name: n, p50_ms,
p95_ms, p99_ms, errors, and server_p50_ms/server_p95_ms/server_p99_ms: the server's own time from its
``Server-Timing`` header, without network and queueing}), ``oneclick_server`` (the server time of
one-clicks whose web process met the frame for the first time, ``first``: it loaded the frame's
stored context, against ``later`` ones; ``oneclick_idle`` the same on the fresh server before the load,
each frame clicked 6 times by one annotator), ``track_flood`` (``scripts/track_flood.py`` before the
load: three 2000-box track requests at once, then three with 2000 obstacles; their statuses and
/healthz meanwhile), ``errors`` (non-2xx answers other than 429, transport failures, and sync
writes the server refused), ``acknowledged_saves`` (creates and updates answered 200/201 with a
version) and ``lost_saves`` (those missing from the database afterwards, or there with an older
version). Exits 1 when anything was lost or errored. Cleans up (drops the db, flushes the redis db,
stops gunicorn, removes the temp dir) unless ``--keep``. Only ever talks to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

from load_bench_client import TIMEOUT_S, Client, Stats, annotator, idle_oneclick_probe

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
HOST = "127.0.0.1"
MAX_ANNOTATORS = 200
MAX_SECONDS = 900.0


def local_only(url: str, what: str) -> str:
    if urlsplit(url).hostname != HOST:
        raise SystemExit(f"load_bench: {what} must be on {HOST}, not {url!r}")
    return url


# --- the environment: database, redis, gunicorn ------------------------------------------------

def run(cmd, env, what, stdin=None, timeout=900) -> str:
    res = subprocess.run(cmd, cwd=ROOT, env=env, input=stdin, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise SystemExit(f"load_bench: {what} failed ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return res.stdout


def admin_url(database_url: str) -> tuple[str, str]:
    parts = urlsplit(database_url)
    return urlunsplit(parts._replace(path="/postgres")), parts.path.lstrip("/")


def db_command(database_url: str, sql: str):
    import psycopg

    url, _ = admin_url(database_url)
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute(sql)


def flush_redis(db: int):
    import redis

    redis.Redis(host=HOST, port=6379, db=db).flushdb()


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def wait_healthy(server: str, proc, seconds: float = 60.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            raise SystemExit(f"load_bench: gunicorn exited with {proc.returncode}")
        try:
            with urllib.request.urlopen(f"{server}/healthz", timeout=2) as res:
                if res.status == 200:
                    return
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.3)
    raise SystemExit(f"load_bench: {server}/healthz did not answer in {seconds:.0f} s")


def track_flood(server: str, plan: dict, env: dict) -> dict:
    """``scripts/track_flood.py`` on the fresh server: three 2000-box track requests at once, and
    three with 2000 obstacles, while /healthz is timed. Each must be refused (4xx) at once."""
    a = plan["assignments"][0]
    out = {}
    for name, extra in (("boxes", ["--boxes", "2000"]), ("obstacles", ["--boxes", "2", "--obstacles", "2000"])):
        line = run([PY, "scripts/track_flood.py", "--server", server, "--assignment", str(a["id"]),
                    f"--capability={a['capability']}", "--requests", "3", *extra], env, f"track flood ({name})")
        got = json.loads(line.strip().splitlines()[-1])
        out[name] = {"statuses": [t["status"] for t in got["track"]], "max_s": max(t["s"] or 0 for t in got["track"]),
                     "healthz": got["healthz"]}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--server", help=f"a running server, http://{HOST}:PORT")
    g.add_argument("--start", action="store_true", help="start its own gunicorn, database and redis db")
    p.add_argument("--database-url", default=os.environ.get("DATABASE_URL", ""),
                   help="with --server: the server's database (default $DATABASE_URL)")
    p.add_argument("--postgres", default=f"postgres://postgres@{HOST}:5432",
                   help="with --start: where to create the fresh database")
    p.add_argument("--redis-db", type=int, default=14, help="with --start: the Redis db number (flushed)")
    p.add_argument("--workers", type=int, default=3, help="with --start: gunicorn workers")
    p.add_argument("--annotators", type=int, default=50)
    p.add_argument("--seconds", type=float, default=60.0,
                   help=f"how long the annotators work (at most {MAX_SECONDS:.0f})")
    p.add_argument("--iterations", type=int, default=0, help="frames per annotator (0: until --seconds)")
    p.add_argument("--think", type=float, default=1.0, help="seconds an annotator pauses between actions")
    p.add_argument("--frames", type=int, default=6, help="frames of the synthetic scene")
    p.add_argument("--keep", action="store_true", help="keep the database, redis db, server and temp dir")
    p.add_argument("--json", help="also write the JSON line to this file")
    args = p.parse_args(argv)
    n = max(1, min(args.annotators, MAX_ANNOTATORS))
    seconds = max(1.0, min(args.seconds, MAX_SECONDS))

    env = dict(os.environ)
    tmp = proc = None
    created_db = None
    t_setup = time.monotonic()
    try:
        if args.start:
            local_only(args.postgres, "--postgres")
            tmp = tempfile.mkdtemp(prefix="sane-load-")
            created_db = f"sane_load_{os.getpid()}"
            database_url = f"{args.postgres.rstrip('/')}/{created_db}"
            redis_url = f"redis://{HOST}:6379/{args.redis_db}"
            db_command(database_url, f'CREATE DATABASE "{created_db}"')
            flush_redis(args.redis_db)
            env.update({"DATABASE_URL": database_url, "REDIS_URL": redis_url, "SANE_VAR_DIR": tmp,
                        "SECRET_KEY": secrets.token_urlsafe(50), "SANE_RATE_ONECLICK": "",
                        "SANE_RATE_TRACK": "", "SANE_RATE_SYNC": "",
                        "DJANGO_SETTINGS_MODULE": "sane_platform.settings"})
            env.pop("CELERY_BROKER_URL", None)  # set-up runs its jobs in-process (no Celery worker here)
            env.pop("MEDIA_ROOT", None)
            run([PY, "manage.py", "migrate", "--noinput"], env, "migrate")
        else:
            server = local_only(args.server.rstrip("/"), "--server")
            if not args.database_url:
                p.error("--server needs --database-url (or $DATABASE_URL): the server's database")
            database_url = local_only(args.database_url, "--database-url")
            env["DATABASE_URL"] = database_url
        run([PY, "manage.py", "import_scenes", "--project", f"load-bench-{os.getpid()}", "--synthetic", "1",
             "--synthetic-frames", str(args.frames)], env, "import_scenes")
        scene = json.loads(run([PY, "-c", "import django; django.setup(); from tasks.models import Scene; "
                                "print(Scene.objects.order_by('-pk').values_list('pk', flat=True)[0])"],
                               {**env, "DJANGO_SETTINGS_MODULE": "sane_platform.settings"}, "find the scene"))
        run([PY, "manage.py", "precompute", "--scene", str(scene), "--wait"],
            {k: v for k, v in env.items() if k != "CELERY_BROKER_URL"}, "precompute")
        plan = json.loads(run([PY, "scripts/load_bench_setup.py", "setup", "--scene", str(scene),
                               "--annotators", str(n)], env, "setup").strip().splitlines()[-1])
        if args.start:
            port = free_port()
            server = f"http://{HOST}:{port}"
            genv = {**env, "CELERY_BROKER_URL": redis_url}
            proc = subprocess.Popen([str(Path(PY).with_name("gunicorn")), "sane_platform.wsgi:application",
                                     "--bind", f"{HOST}:{port}", "--workers", str(args.workers), "--timeout", "60",
                                     "--log-level", "warning"],
                                    cwd=ROOT, env=genv, start_new_session=True,
                                    stdout=subprocess.DEVNULL, stderr=open(Path(tmp) / "gunicorn.log", "w"))
            wait_healthy(server, proc)
        setup_s = time.monotonic() - t_setup
        idle = idle_oneclick_probe(server, plan) if args.start else None
        flood = track_flood(server, plan, env) if args.start else None

        stats = Stats()
        deadline = time.monotonic() + seconds
        started = time.monotonic()
        threads = []
        for k, a in enumerate(plan["assignments"]):
            c = Client(server, a["id"], a["capability"], stats, deadline)
            t = threading.Thread(target=annotator, args=(c, plan, k, args.think, args.iterations, stats), daemon=True)
            threads.append(t)
            t.start()
            time.sleep(min(0.05, seconds / 100))  # a short ramp, not one thundering instant
        for t in threads:
            t.join(timeout=max(0.0, deadline - time.monotonic()) + TIMEOUT_S + 5)
        ran_s = time.monotonic() - started

        check = json.loads(run([PY, "scripts/load_bench_setup.py", "verify"], env, "verify",
                               stdin=json.dumps({"saves": stats.saves})).strip().splitlines()[-1])
        endpoints = stats.summary()
        errors = sum(e["errors"] for e in endpoints.values()) + stats.refused_ops
        out = {"annotators": n, "seconds": round(ran_s, 1), "setup_seconds": round(setup_s, 1),
               "think_s": args.think, "rate_limits": "off" if args.start else "server's (429 waited out)",
               "endpoints": endpoints, "oneclick_server": stats.oneclick_first_and_later(),
               "oneclick_idle": idle, "track_flood": flood, "errors": errors, "refused_sync_ops": stats.refused_ops,
               "throttled": stats.throttled, "acknowledged_saves": len(stats.saves),
               "boxes_checked": check["checked_boxes"], "lost_saves": check["lost"],
               "error_examples": stats.error_examples[:5], "lost_examples": check["lost_examples"][:5]}
        line = json.dumps(out)
        print(line, flush=True)
        if args.json:
            Path(args.json).write_text(line + "\n")
        return 1 if errors or check["lost"] else 0
    finally:
        if not args.keep:
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
            if args.start:
                try:
                    flush_redis(args.redis_db)
                except Exception as exc:  # noqa: BLE001 - clean-up goes on
                    print(f"load_bench: redis flush failed: {exc}", file=sys.stderr)
                if created_db:
                    try:
                        db_command(args.postgres + "/x", f'DROP DATABASE IF EXISTS "{created_db}" WITH (FORCE)')
                    except Exception as exc:  # noqa: BLE001
                        print(f"load_bench: drop database failed: {exc}", file=sys.stderr)
                if tmp:
                    shutil.rmtree(tmp, ignore_errors=True)
        elif proc is not None:
            print(f"load_bench: kept gunicorn pid {proc.pid} at {server}, db {created_db}, dir {tmp}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
