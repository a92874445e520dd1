"""A model server for the tests: the project's reference server (``python -m sane.serve``) as a real
process on 127.0.0.1, and a misbehaving one (down, slow, 500, malformed, oversized) in a thread."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from werkzeug.serving import make_server
from werkzeug.wrappers import Request, Response

from sane.modelserver import CONTRACT_VERSION

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def reference_server(*args: str, timeout: float = 120.0):
    """Start ``python -m sane.serve --port 0 ARGS``; yields its URL; stops it (by its own pid)."""
    proc = subprocess.Popen([sys.executable, "-m", "sane.serve", "--port", "0", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = ""
        deadline = time.monotonic() + timeout
        while "listening on" not in line:
            line = proc.stdout.readline()
            if not line and (proc.poll() is not None or time.monotonic() > deadline):
                raise RuntimeError("the reference server did not start")
        yield line.rsplit(" ", 1)[1].strip()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


class BadServer:
    """A server that breaks the contract the way ``mode`` says; ``mode = "good"`` answers one box."""

    def __init__(self):
        self.mode = "good"
        self.calls = 0
        self.release = threading.Event()

    def box(self, box):
        return {"contract": CONTRACT_VERSION, "results": [{"id": self.task_id, "result": [
            {"type": "cuboid", "value": {"box": box, "class": "Car", "score": 0.9}}]}]}

    def __call__(self, environ, start_response):
        request = Request(environ)
        path = request.path
        if path == "/health":
            resp = Response(json.dumps({"status": "UP"}), mimetype="application/json")
            return resp(environ, start_response)
        if path == "/setup":
            resp = Response(json.dumps({"model_version": "bad-1"}), mimetype="application/json")
            return resp(environ, start_response)
        self.calls += 1
        body = json.loads(request.get_data())
        self.task_id = body["tasks"][0]["id"]
        mode = self.mode
        if mode == "slow":
            self.release.wait(5)
            mode = "good"
        if mode == "500":
            resp = Response("Internal Server Error", status=500, mimetype="text/plain")
        elif mode == "html":
            resp = Response("<html>oops</html>", mimetype="text/html")
        elif mode == "shape":
            resp = Response(json.dumps(self.box([1.0, 2.0, 3.0])), mimetype="application/json")
        elif mode == "nan":
            resp = Response(json.dumps(self.box([10.0, 0, 0, 4, 2, 1.5, float("nan")])), mimetype="application/json")
        elif mode == "km":
            resp = Response(json.dumps(self.box([10.0, 0, 0, 1000.0, 2, 1.5, 0])), mimetype="application/json")
        elif mode == "huge":
            resp = Response(b'{"results": ["' + b"x" * (17 << 20) + b'"]}', mimetype="application/json")
        else:
            resp = Response(json.dumps(self.box([10.0, 0, -0.9, 4, 2, 1.5, 0.1])), mimetype="application/json")
        return resp(environ, start_response)


@contextmanager
def bad_server():
    app = BadServer()
    server = make_server("127.0.0.1", 0, app, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}", app
    finally:
        app.release.set()
        server.shutdown()
        thread.join(5)
