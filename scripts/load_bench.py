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
assignment once, then per frame GET its points, one-click a point inside an object (the setup step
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
import random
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
import uuid
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
HOST = "127.0.0.1"
MAX_ANNOTATORS = 200
MAX_SECONDS = 900.0
TIMEOUT_S = 30.0


def now_iso() -> str:
    return datetime.now(UTC).isoformat()


def local_only(url: str, what: str) -> str:
    if urlsplit(url).hostname != HOST:
        raise SystemExit(f"load_bench: {what} must be on {HOST}, not {url!r}")
    return url


# --- measurements ------------------------------------------------------------------------------

class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.lat: dict[str, list[float]] = {}
        self.err: dict[str, int] = {}
        self.throttled = 0
        self.refused_ops = 0
        self.error_examples: list[str] = []
        self.saves: list[list] = []  # [assignment, uid, version]
        self.server: dict[str, list[float]] = {}  # the server's own time (Server-Timing), seconds

    def record_server(self, name: str, seconds: float):
        with self.lock:
            self.server.setdefault(name, []).append(seconds)

    def record(self, name: str, seconds: float, ok: bool, why: str = ""):
        with self.lock:
            self.lat.setdefault(name, []).append(seconds)
            if not ok:
                self.err[name] = self.err.get(name, 0) + 1
                if len(self.error_examples) < 10:
                    self.error_examples.append(f"{name}: {why}"[:200])

    def summary(self) -> dict:
        out = {}
        for name, values in sorted(self.lat.items()):
            out[name] = {"n": len(values), **percentiles(values), "errors": self.err.get(name, 0)}
            server = self.server.get(name)
            if server:
                out[name].update({f"server_{k}": v for k, v in percentiles(server).items()})
        return out

    def oneclick_first_and_later(self) -> dict:
        """One-click's server time when the web process first meets the frame (it loads the stored
        context) against later clicks (context in memory): a first click should cost the same."""
        out = {}
        for kind in ("first", "later"):
            values = self.server.get(f"oneclick_{kind}") or []
            out[kind] = {"n": len(values), **({f"server_{k}": v for k, v in percentiles(values).items()}
                                               if values else {})}
        return out


def percentiles(values: list[float]) -> dict:
    v = sorted(values)

    def pct(q):
        return round(v[min(len(v) - 1, int(q * len(v)))] * 1000, 1)

    return {"p50_ms": pct(0.50), "p95_ms": pct(0.95), "p99_ms": pct(0.99)}


def server_seconds(header: str | None) -> float | None:
    """The ``app`` entry of a Server-Timing header, in seconds."""
    for part in (header or "").split(","):
        name, _, rest = part.strip().partition(";")
        if name == "app" and rest.startswith("dur="):
            try:
                return float(rest[4:]) / 1000.0
            except ValueError:
                return None
    return None


class Client:
    def __init__(self, server: str, assignment: int, capability: str, stats: Stats, deadline: float):
        self.base = f"{server}/api/assignments/{assignment}/"
        self.assignment = assignment
        self.headers = {"X-Sane-Capability": capability, "Accept": "application/json"}
        self.stats = stats
        self.deadline = deadline

    def call(self, name: str, method: str, path: str, body=None, raw: bool = False):
        """One request, timed; a 429 is waited out (Retry-After) and retried while time is left."""
        data = None if body is None else json.dumps(body).encode()
        headers = dict(self.headers)
        if data is not None:
            headers["Content-Type"] = "application/json"
        while True:
            req = urllib.request.Request(self.base + path, data=data, method=method, headers=headers)
            started = time.perf_counter()
            try:
                with urllib.request.urlopen(req, timeout=TIMEOUT_S) as res:
                    payload = res.read()
                    status = res.status
                    server = server_seconds(res.headers.get("Server-Timing"))
            except urllib.error.HTTPError as exc:
                payload, status = exc.read(), exc.code
                if status == 429:
                    wait = float(exc.headers.get("Retry-After") or 1)
                    with self.stats.lock:
                        self.stats.throttled += 1
                    if time.monotonic() + wait >= self.deadline:  # no time left: wait the run out
                        time.sleep(max(0.0, self.deadline - time.monotonic()))
                        return None
                    time.sleep(wait)
                    continue
            except (urllib.error.URLError, TimeoutError, OSError) as exc:
                self.stats.record(name, time.perf_counter() - started, False, f"{exc.__class__.__name__}: {exc}")
                return None
            took = time.perf_counter() - started
            ok = 200 <= status < 300
            self.stats.record(name, took, ok, f"{status} {payload[:150]!r}")
            if not ok:
                return None
            if server is not None:
                self.stats.record_server(name, server)
            answer = payload if raw else json.loads(payload or b"null")
            if name == "oneclick" and server is not None and isinstance(answer, dict):
                self.stats.record_server("oneclick_later" if answer.get("context_cached") else "oneclick_first",
                                         server)
            return answer


def idle_oneclick_probe(server: str, plan: dict, rounds: int = 6) -> dict:
    """Before the load, on the fresh server (each web process warmed up by a few GETs first): open
    each frame as the tool does (its points, 0.3 s, then a one-click), ``rounds`` times over, so
    every web process meets each frame first and then again. ``first``: the click's process had
    not loaded the frame's context (neither for an earlier click nor ahead, ``prefetch``).
    Returns the server time of both kinds, as ``Stats.oneclick_first_and_later``."""
    stats = Stats()
    a = plan["assignments"][0]
    client = Client(server, a["id"], a["capability"], stats, time.monotonic() + 120)
    for _ in range(2 * rounds):  # every web process opens its database connection first
        client.call("warm-up", "GET", "")
    for _ in range(rounds):
        for frame, clicks in sorted(plan["clicks"].items(), key=lambda kv: int(kv[0])):
            if clicks:  # as the tool does: the frame's points, a look, then the click
                client.call("points", "GET", f"frames/{frame}/points", raw=True)
                time.sleep(0.3)
                client.call("oneclick", "POST", f"frames/{frame}/oneclick/", {"click": clicks[0]["click"]})
    return stats.oneclick_first_and_later()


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


def annotator(client: Client, plan: dict, index: int, think: float, iterations: int, stats: Stats):
    rng = random.Random(index)
    frames = plan["frames"]
    have: set[tuple[int, int]] = set()  # (frame, track_id) of this annotator's live boxes

    def pause():
        time.sleep(think * rng.uniform(0.5, 1.5))

    def alive():
        return time.monotonic() < client.deadline

    def sync(ops, events):
        answer = client.call("sync", "POST", "sync/", {"ops": ops, "events": events})
        if answer is None:
            return {}
        done = {}
        for r in answer.get("results", []):
            if r.get("status") in (200, 201) and r.get("box") and r["box"].get("version") is not None:
                with stats.lock:
                    stats.saves.append([client.assignment, str(r["uid"]), int(r["box"]["version"])])
                done[r["id"]] = r["box"]
            else:
                with stats.lock:
                    stats.refused_ops += 1
                    if len(stats.error_examples) < 10:
                        stats.error_examples.append(f"sync op: {json.dumps(r)[:180]}")
        return done

    if client.call("assignment", "GET", "") is None:
        return
    carried: list[dict] = []
    pos = rng.randrange(len(frames))
    done_frames = 0
    while alive() and (iterations <= 0 or done_frames < iterations):
        i = frames[pos % len(frames)]
        nxt = frames[(pos + 1) % len(frames)]
        pos += 1
        done_frames += 1
        if client.call("points", "GET", f"frames/{i}/points", raw=True) is None or not alive():
            continue
        events = [{"uid": uuid.uuid4().hex, "kind": "frame_view", "frame": i, "client_time": now_iso()}]
        boxes: list[dict] = []
        ops = []
        for c in carried:  # the boxes carried here from the previous frame
            if (i, c["track_id"]) in have:
                continue
            ops.append({"id": uuid.uuid4().hex, "op": "create", "uid": str(uuid.uuid4()), "base": None,
                        "client_time": now_iso(),
                        "state": {"frame": i, "track_id": c["track_id"], "class_name": c["class_name"],
                                  "source": "tracked", "box": c["box"]}})
        carried = []
        if ops:
            for box in sync(ops, []).values():
                have.add((i, box["track_id"]))
                boxes.append(box)
        pause()
        clicks = plan["clicks"].get(str(i)) or []
        if clicks and alive():
            c = clicks[rng.randrange(len(clicks))]
            click = [v + rng.uniform(-0.05, 0.05) for v in c["click"][:2]] + [c["click"][2]]
            fit = client.call("oneclick", "POST", f"frames/{i}/oneclick/", {"click": click})
            if fit and fit.get("ok") and fit.get("box") and alive():
                pause()
                op = {"id": uuid.uuid4().hex, "op": "create", "uid": str(uuid.uuid4()), "base": None,
                      "client_time": now_iso(),
                      "state": {"frame": i, "class_name": fit.get("class_name") or c["class_name"],
                                "source": "one_click", "box": fit["box"]}}
                box = sync([op], events).get(op["id"])
                events = []
                for _ in range(2):  # nudges
                    if box is None or not alive():
                        break
                    pause()
                    moved = list(box["box"])
                    moved[0] += rng.uniform(-0.1, 0.1)
                    moved[6] = (moved[6] + rng.uniform(-0.05, 0.05) + 3.141592653589793) % 6.283185307179586 \
                        - 3.141592653589793
                    up = {"id": uuid.uuid4().hex, "op": "update", "uid": box["uid"], "base": box["version"],
                          "client_time": now_iso(), "state": {"box": moved}}
                    box = sync([up], [{"uid": uuid.uuid4().hex, "kind": "pan", "frame": i,
                                       "client_time": now_iso()}]).get(up["id"]) or None
                if box is not None:
                    have.add((i, box["track_id"]))
                    boxes.append(box)
        if events and alive():
            sync([], events)
        if boxes and nxt != frames[0] and alive():  # carry to the next frame (not past the last)
            pause()
            answer = client.call("track", "POST", f"frames/{i}/track/",
                                 {"boxes": [{"track_id": b["track_id"], "box": b["box"]} for b in boxes[-20:]]})
            if answer:
                by_track = {b["track_id"]: b for b in boxes}
                carried = [{"track_id": t["track_id"], "box": t["box"],
                            "class_name": by_track.get(t["track_id"], {}).get("class_name", "Car")}
                           for t in answer.get("boxes", [])]
        pause()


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
