#!/usr/bin/env python3
"""Can one link stall the server? Fire N oversized track requests at once and time /healthz meanwhile.

    python scripts/track_flood.py --server http://127.0.0.1:8790 --assignment 1 --capability <signed link value>

Sends ``--requests`` (3) concurrent POSTs of ``--boxes`` (2000) boxes (and ``--obstacles``) to
``/api/assignments/<id>/frames/<frame>/track/`` with the capability header, and polls ``/healthz``
every 0.1 s until they have all answered or ``--seconds`` (5) have passed. Prints one JSON line: each
track request's status and seconds, and the /healthz latencies (count, median, max). Bounded on
purpose: only a server on this machine (127.0.0.1, localhost, ::1), a few seconds, a few requests.
Exits 1 when a track request was not refused (answered below 400, or not in time), else 0.
Standard library only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import threading
import time
import urllib.error
import urllib.request
from urllib.parse import urlsplit

LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1"}
MAX_REQUESTS = 10
MAX_SECONDS = 30.0


def _post(url: str, body: bytes, capability: str, timeout: float) -> tuple[int | None, float, str]:
    req = urllib.request.Request(url, data=body, method="POST",
                                 headers={"Content-Type": "application/json", "Accept": "application/json",
                                          "X-Sane-Capability": capability})
    started = time.perf_counter()
    try:
        with urllib.request.urlopen(req, timeout=timeout) as res:
            status, text = res.status, res.read(300).decode("utf-8", "replace")
    except urllib.error.HTTPError as exc:
        status, text = exc.code, exc.read(300).decode("utf-8", "replace")
    except (urllib.error.URLError, TimeoutError, OSError) as exc:
        status, text = None, f"{exc.__class__.__name__}: {exc}"
    return status, round(time.perf_counter() - started, 3), text


def _get_seconds(url: str, timeout: float) -> float | None:
    started = time.perf_counter()
    try:
        with urllib.request.urlopen(url, timeout=timeout) as res:
            res.read()
    except (urllib.error.URLError, TimeoutError, OSError):
        return None
    return time.perf_counter() - started


def track_body(boxes: int, obstacles: int, method: str) -> bytes:
    base = [12.0, 3.0, -0.9, 3.5, 1.5, 1.4, 0.3]
    carried = [{"track_id": i + 1, "box": [base[0] + 4.0 * (i % 40), base[1] + 4.0 * (i // 40), *base[2:]]}
               for i in range(boxes)]
    obst = [[base[0] + 4.0 * (i % 40) + 1.0, base[1] - 4.0 * (i // 40), *base[2:]] for i in range(obstacles)]
    return json.dumps({"method": method, "boxes": carried, "obstacles": obst}).encode()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server", default="http://127.0.0.1:8790")
    p.add_argument("--assignment", type=int, required=True)
    p.add_argument("--capability", required=True, help="the signed value of the assignment's link")
    p.add_argument("--frame", type=int, default=0)
    p.add_argument("--requests", type=int, default=3)
    p.add_argument("--boxes", type=int, default=2000)
    p.add_argument("--obstacles", type=int, default=0)
    p.add_argument("--method", default="guided")
    p.add_argument("--seconds", type=float, default=5.0, help="how long to wait for the answers (at most 30)")
    args = p.parse_args(argv)

    server = args.server.rstrip("/")
    if urlsplit(server).hostname not in LOCAL_HOSTS:
        p.error(f"only a server on this machine ({', '.join(sorted(LOCAL_HOSTS))}), not {server}")
    n = max(1, min(args.requests, MAX_REQUESTS))
    seconds = max(0.5, min(args.seconds, MAX_SECONDS))
    url = f"{server}/api/assignments/{args.assignment}/frames/{args.frame}/track/"
    body = track_body(args.boxes, args.obstacles, args.method)

    baseline = _get_seconds(f"{server}/healthz", timeout=seconds)
    results: list = [None] * n

    def fire(i):
        results[i] = _post(url, body, args.capability, timeout=seconds)

    threads = [threading.Thread(target=fire, args=(i,), daemon=True) for i in range(n)]
    started = time.perf_counter()
    for t in threads:
        t.start()
    health: list[float] = []
    failed = 0
    deadline = started + seconds
    while time.perf_counter() < deadline:
        took = _get_seconds(f"{server}/healthz", timeout=max(0.1, deadline - time.perf_counter()))
        if took is None:
            failed += 1
        else:
            health.append(took)
        if not any(t.is_alive() for t in threads):
            break
        time.sleep(0.1)
    for t in threads:
        t.join(timeout=max(0.0, deadline - time.perf_counter()) + 1.0)
    out = {
        "server": server, "requests": n, "boxes": args.boxes, "obstacles": args.obstacles, "method": args.method,
        "track": [{"status": r[0], "s": r[1], "answer": r[2][:160]} if r else {"status": None, "s": None,
                                                                              "answer": "no answer in time"}
                  for r in results],
        "all_answered_s": round(time.perf_counter() - started, 3),
        "healthz_before_ms": None if baseline is None else round(baseline * 1000, 1),
        "healthz": {"count": len(health), "failed": failed,
                    "median_ms": round(statistics.median(health) * 1000, 1) if health else None,
                    "max_ms": round(max(health) * 1000, 1) if health else None},
    }
    print(json.dumps(out))
    stalled = any(r is None or r[0] is None or r[0] < 400 for r in results)
    return 1 if stalled else 0


if __name__ == "__main__":
    sys.exit(main())
