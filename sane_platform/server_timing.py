"""``Server-Timing: app;dur=<ms>`` on every response: the time spent in Django, so a client (the
browser's developer tools, ``scripts/load_bench.py``) can tell server time from network and queueing."""

from __future__ import annotations

import time


class ServerTimingMiddleware:
    def __init__(self, get_response):
        self.get_response = get_response

    def __call__(self, request):
        started = time.perf_counter()
        response = self.get_response(request)
        took = (time.perf_counter() - started) * 1000.0
        previous = response.get("Server-Timing")
        entry = f"app;dur={took:.1f}"
        response["Server-Timing"] = f"{previous}, {entry}" if previous else entry
        return response
