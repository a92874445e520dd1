"""The annotators' side of scripts/load_bench.py: what each one does over HTTP, and what it measures."""

from __future__ import annotations

import json
import random
import threading
import time
import urllib.error
import urllib.request
import uuid
from datetime import UTC, datetime

TIMEOUT_S = 30.0


def now_iso() -> str:
    return datetime.now(UTC).isoformat()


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

    def bucket(self, name: str, url: str) -> tuple[bytes, int]:
        """GET a signed bucket URL; timed on its own as ``<name>_bucket`` (and within ``name``)."""
        started = time.perf_counter()
        payload, status = _bucket_get(url)
        self.stats.record(f"{name}_bucket", time.perf_counter() - started, 200 <= status < 300,
                          f"{status} {payload[:150]!r}")
        return payload, status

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
                    signed = raw and res.headers.get("X-Sane-Storage") == "signed"
                if signed:  # S3: a signed URL of the bucket, fetched as the tool does (no capability sent)
                    payload, status = self.bucket(name, json.loads(payload)["url"])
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


def _bucket_get(url: str) -> tuple[bytes, int]:
    try:
        with urllib.request.urlopen(url, timeout=TIMEOUT_S) as res:
            return res.read(), res.status
    except urllib.error.HTTPError as exc:
        return exc.read(), exc.code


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
