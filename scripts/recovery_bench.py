#!/usr/bin/env python3
"""Recovery benchmark: a Celery worker SIGKILLed mid-precompute has its jobs done within 5 minutes.

    python scripts/recovery_bench.py                  # about 5 minutes, mostly waiting for the redelivery
    python scripts/recovery_bench.py --frames 12 --redis-db 13 --timeout 420 --json out.json

Measures the platform's redelivery under its DEFAULT settings (``sane_platform/celery.py``: visibility
timeout 240 s, restore interval 10 s, unacked_restore_throttle 1); a ``CELERY_VISIBILITY_TIMEOUT`` in the
caller's environment is dropped, not used. It creates a fresh PostgreSQL database (``sane_recovery_<pid>``),
flushes Redis db ``--redis-db`` (13), migrates, imports one synthetic scene
(``import_scenes --synthetic 1 --synthetic-frames N``), starts a worker (``celery -A sane_platform worker
--concurrency 1 --loglevel warning``, its own process group) and queues the scene's precompute through the
platform's own path (``manage.py precompute --scene ID``: with a broker configured it queues the chord of
``tasks.precompute_frame`` jobs, then ``tasks.precompute_tracks``, and returns). Once at least one frame's
PrecomputeRun is stored but the scene is not ready, it SIGKILLs the worker's whole process group (its job in
hand stays unacknowledged in Redis), starts a second worker and times until the scene is ``ready``. The
database is polled directly (psycopg, the platform's own tables); this process never imports Django.

Prints one JSON line: ``visibility_timeout_s``, ``restore_interval_s`` and ``restore_throttle`` (what the
first worker reported it runs with: ``celery inspect conf``), ``frames``, ``scene``, ``runs_before_kill``
(frame runs stored when it was killed), ``killed_at_s`` (queueing to the kill), ``recovered_s`` (the kill to
the scene ``ready``; null when it never was), ``status`` (the scene's, at the end), ``frame_runs`` (frame
runs stored at the end), ``duplicate_proposals`` ((frame, ordinal) pairs stored twice: a redelivery must add
nothing), ``limit_s`` (300) and ``within_limit`` (ready, every frame run once, no duplicates, and
``recovered_s`` <= ``limit_s``). Exits 1 unless ``within_limit``: not ready within ``--timeout`` (420 s after
the kill), or over the limit. Cleans up (kills the workers, drops the db, flushes the redis db, removes the
temp dir) unless ``--keep``. Only ever talks to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlsplit

sys.path.insert(0, str(Path(__file__).resolve().parent))
load_bench = importlib.import_module("load_bench")  # its database, redis and environment helpers

ROOT = load_bench.ROOT
PY = load_bench.PY
HOST = load_bench.HOST
LIMIT_S = 300.0
POLL_S = 0.2
WORKER_READY_S = 120.0
FIRST_RUN_S = 300.0


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--postgres", default=f"postgres://postgres@{HOST}:5432",
                   help="where to create the fresh database")
    p.add_argument("--redis-db", type=int, default=13, help="the Redis db number (flushed before and after)")
    p.add_argument("--frames", type=int, default=12, help="frames of the synthetic scene (at least 2)")
    p.add_argument("--timeout", type=float, default=420.0,
                   help="seconds after the kill to wait for the scene to be ready")
    p.add_argument("--keep", action="store_true", help="keep the database, redis db, workers and temp dir")
    p.add_argument("--json", help="also write the JSON line to this file")
    args = p.parse_args(argv)
    if args.frames < 2:
        p.error("--frames must be at least 2: the worker is killed with a frame done and one in hand")
    if not 0 <= args.redis_db <= 15:
        p.error("--redis-db must be 0..15")
    if args.timeout <= 0:
        p.error("--timeout must be positive")
    if urlsplit(args.postgres).hostname != HOST:
        p.error(f"--postgres must be on {HOST}, not {args.postgres!r}")
    return args


def bench_env(base: dict, database_url: str, redis_url: str, var_dir: str) -> dict:
    """The environment of every command and worker: this run's database, broker and files, default timings."""
    env = {k: v for k, v in base.items()
           if k not in ("CELERY_VISIBILITY_TIMEOUT", "CELERY_RESULT_BACKEND", "MEDIA_ROOT")}
    env.update({"DATABASE_URL": database_url, "REDIS_URL": redis_url, "CELERY_BROKER_URL": redis_url,
                "SANE_VAR_DIR": var_dir, "MEDIA_ROOT": str(Path(var_dir) / "media"),
                "SECRET_KEY": base.get("SECRET_KEY") or secrets.token_urlsafe(50),
                "DJANGO_SETTINGS_MODULE": "sane_platform.settings", "PYTHONUNBUFFERED": "1"})
    return env


def transport_settings(conf_reply: dict | None, node: str) -> dict:
    """The worker's redelivery settings from its ``inspect conf`` reply ({node: {setting: value}})."""
    options = ((conf_reply or {}).get(node) or {}).get("broker_transport_options") or {}
    return {"visibility_timeout_s": options.get("visibility_timeout"),
            "restore_interval_s": options.get("unacked_restore_interval"),
            "restore_throttle": options.get("unacked_restore_throttle")}


def summarize(transport: dict, *, frames: int, scene: int | None, runs_before_kill: int | None,
              killed_at_s: float | None, recovered_s: float | None, status: str | None, frame_runs: int | None,
              duplicates: int | None, limit_s: float = LIMIT_S) -> dict:
    """The JSON line: ``within_limit`` only when the scene is ready, whole, without duplicates, in time."""
    within = (status == "ready" and recovered_s is not None and recovered_s <= limit_s
              and frame_runs == frames and duplicates == 0)
    return {**transport, "frames": frames, "scene": scene, "runs_before_kill": runs_before_kill,
            "killed_at_s": None if killed_at_s is None else round(killed_at_s, 1),
            "recovered_s": None if recovered_s is None else round(recovered_s, 1),
            "status": status, "frame_runs": frame_runs, "duplicate_proposals": duplicates,
            "limit_s": int(limit_s) if float(limit_s).is_integer() else limit_s, "within_limit": bool(within)}


# --- the environment ---------------------------------------------------------------------------

def run(cmd, env, what, timeout=900) -> str:
    res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise SystemExit(f"recovery_bench: {what} failed ({res.returncode}):\n{res.stdout[-2000:]}\n"
                         f"{res.stderr[-3000:]}")
    return res.stdout


class Worker:
    """``celery -A sane_platform worker`` in its own process group, logging to the temp dir."""

    def __init__(self, name: str, env: dict, var_dir: str):
        self.node = f"{name}@{socket.gethostname()}"
        self.log_path = Path(var_dir) / f"{name}.log"
        self._log = open(self.log_path, "w")  # closed in stop() and kill()
        self.proc = subprocess.Popen(
            [str(Path(PY).with_name("celery")), "-A", "sane_platform", "worker", "-n", self.node,
             "--concurrency", "1", "--loglevel", "warning"],
            cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)

    def log_tail(self, chars: int = 3000) -> str:
        try:
            return self.log_path.read_text()[-chars:]
        except OSError:
            return ""

    def wait_ready(self, client, seconds: float = WORKER_READY_S):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise SystemExit(f"recovery_bench: worker {self.node} exited with {self.proc.returncode}:\n"
                                 f"{self.log_tail()}")
            if client.control.ping(destination=[self.node], timeout=1.0):
                return
            time.sleep(0.5)
        raise SystemExit(f"recovery_bench: worker {self.node} did not answer a ping in {seconds:.0f} s:\n"
                         f"{self.log_tail()}")

    def signal_group(self, sig: int, wait: float = 30.0) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                if sig != signal.SIGKILL:
                    self.signal_group(signal.SIGKILL, wait)
                    return
        else:  # the leader is gone; a child left in its group goes too
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        self._log.close()

    def kill(self) -> None:
        self.signal_group(signal.SIGKILL)

    def stop(self) -> None:
        self.signal_group(signal.SIGTERM)


class Db:
    """Reads the platform's tables of this run's database directly (no Django in this process)."""

    def __init__(self, database_url: str):
        import psycopg

        self.conn = psycopg.connect(database_url, autocommit=True)

    def one(self, sql: str, params=()):
        return self.conn.execute(sql, params).fetchone()

    def scene(self) -> int:
        return self.one("SELECT id FROM tasks_scene ORDER BY id DESC LIMIT 1")[0]

    def status(self, scene: int) -> str:
        return self.one("SELECT status FROM tasks_scene WHERE id = %s", (scene,))[0]

    def frame_runs(self, scene: int) -> int:
        return self.one("SELECT count(*) FROM tasks_precomputerun WHERE scene_id = %s AND step = 'frame'",
                        (scene,))[0]

    def duplicates(self, scene: int) -> int:
        return self.one(
            "SELECT count(*) FROM (SELECT p.frame_id FROM tasks_proposal p JOIN tasks_frame f ON f.id = p.frame_id "
            "WHERE f.scene_id = %s AND p.kind = 'auto' GROUP BY p.frame_id, p.ordinal, p.model_version "
            "HAVING count(*) > 1) d", (scene,))[0]

    def close(self):
        self.conn.close()


def main(argv=None) -> int:
    args = parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="sane-recovery-")
    created_db = f"sane_recovery_{os.getpid()}"
    database_url = f"{args.postgres.rstrip('/')}/{created_db}"
    redis_url = f"redis://{HOST}:6379/{args.redis_db}"
    env = bench_env(dict(os.environ), database_url, redis_url, tmp)
    workers: list[Worker] = []
    client = db = None
    db_created = False
    try:
        load_bench.db_command(database_url, f'CREATE DATABASE "{created_db}"')
        db_created = True
        load_bench.flush_redis(args.redis_db)
        run([PY, "manage.py", "migrate", "--noinput"], env, "migrate")
        run([PY, "manage.py", "import_scenes", "--project", f"recovery-bench-{os.getpid()}", "--synthetic", "1",
             "--synthetic-frames", str(args.frames)], env, "import_scenes")
        db = Db(database_url)
        scene = db.scene()

        from celery import Celery

        client = Celery("recovery-bench", broker=redis_url, backend=redis_url, set_as_current=False)
        client.conf.update(task_serializer="json", result_serializer="json", accept_content=["json"])
        first = Worker(f"recovery-a-{os.getpid()}", env, tmp)
        workers.append(first)
        first.wait_ready(client)
        transport = transport_settings(client.control.inspect(destination=[first.node], timeout=5.0).conf(),
                                       first.node)

        queued = time.monotonic()
        run([PY, "manage.py", "precompute", "--scene", str(scene)], env, "precompute (queue)")
        end = time.monotonic() + FIRST_RUN_S
        runs = 0
        while time.monotonic() < end:
            runs = db.frame_runs(scene)
            if runs >= 1 or first.proc.poll() is not None:
                break
            time.sleep(POLL_S)
        status = db.status(scene)
        if runs < 1 or status == "ready" or runs >= args.frames:
            raise SystemExit(f"recovery_bench: nothing to kill mid-scene ({runs} of {args.frames} frame runs, "
                             f"scene {status}):\n{first.log_tail()}")
        first.kill()  # SIGKILL, the whole group: the job in hand stays unacknowledged
        killed = time.monotonic()
        runs_before_kill = db.frame_runs(scene)
        second = Worker(f"recovery-b-{os.getpid()}", env, tmp)
        workers.append(second)

        recovered = None
        end = killed + args.timeout
        while time.monotonic() < end:
            status = db.status(scene)
            if status in ("ready", "failed"):
                if status == "ready":
                    recovered = time.monotonic() - killed
                break
            if second.proc.poll() is not None:
                print(f"recovery_bench: the second worker exited:\n{second.log_tail()}", file=sys.stderr)
                break
            time.sleep(POLL_S)
        out = summarize(transport, frames=args.frames, scene=scene, runs_before_kill=runs_before_kill,
                        killed_at_s=killed - queued, recovered_s=recovered, status=status,
                        frame_runs=db.frame_runs(scene), duplicates=db.duplicates(scene))
        line = json.dumps(out)
        print(line, flush=True)
        if args.json:
            Path(args.json).write_text(line + "\n")
        if not out["within_limit"]:
            print(f"recovery_bench: not within the limit; second worker's log:\n{second.log_tail()}", file=sys.stderr)
        return 0 if out["within_limit"] else 1
    finally:
        if db is not None:
            db.close()
        if client is not None:
            client.close()
        if not args.keep:
            for w in workers:
                w.stop()
            try:
                load_bench.flush_redis(args.redis_db)
            except Exception as exc:  # noqa: BLE001 - clean-up goes on
                print(f"recovery_bench: redis flush failed: {exc}", file=sys.stderr)
            if db_created:
                try:
                    load_bench.db_command(database_url, f'DROP DATABASE IF EXISTS "{created_db}" WITH (FORCE)')
                except Exception as exc:  # noqa: BLE001
                    print(f"recovery_bench: drop database failed: {exc}", file=sys.stderr)
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            alive = ", ".join(f"{w.node} (pid {w.proc.pid})" for w in workers if w.proc.poll() is None)
            print(f"recovery_bench: kept workers [{alive}], db {created_db}, redis db {args.redis_db}, dir {tmp}",
                  file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
