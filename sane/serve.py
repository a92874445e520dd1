"""``python -m sane.serve``: the reference model server of the contract (docs/model-server.md).

It answers ``GET /health``, ``POST /setup`` and ``POST /predict`` with the platform's own
proposals (``sane.proposals.propose_frame``, scored by ``--scorer``, the engine's default) or, with
``--segmenter-model FILE``, scored by a promoted segmenter's model file. It is a plain WSGI
application on Werkzeug: ``python -m sane.serve --port 9090`` runs Werkzeug's threaded server (one
machine, tests), ``gunicorn 'sane.serve:create_app()'`` runs it on gunicorn (``SANE_SERVE_*``
environment variables give the options there). A team wraps its own detector by replacing
``ReferenceDetector.detect``: everything else (decoding the points, validating, answering) stays.
"""

from __future__ import annotations

import argparse
import hmac
import json
import logging
import os
import sys
import threading
import urllib.request

import numpy as np
from werkzeug.exceptions import HTTPException
from werkzeug.wrappers import Request, Response

from sane.errors import InputError
from sane.modelserver.contract import CONTRACT_VERSION, ContractError, decode_points, regions

log = logging.getLogger("sane.serve")
MAX_REQUEST_BYTES = 256 << 20  # a million points inline, with room
FETCH_TIMEOUT = 30.0


class ReferenceDetector:
    """The platform's proposals as a detector: ``detect(points, pose, sensor) -> (boxes, classes,
    scores, point_counts)``. Replace this class to serve another model."""

    def __init__(self, scorer: str | None = None, segmenter_model: str | None = None, segmenter_loss: str = "ce"):
        from sane import proposals

        self._proposals = proposals
        if segmenter_model:
            from sane.segmentation import get_segmenter

            self.scorer = get_segmenter(segmenter_loss, model=segmenter_model)
            self.version = f"{proposals.proposer_version(proposals.NO_SCORER)}+{self.scorer.name}-{self.scorer.version}"
        else:
            name = scorer or proposals.DEFAULT_SCORER
            self.scorer = proposals.get_scorer(name)
            self.version = proposals.proposer_version(name)
        self._lock = threading.Lock()  # one frame at a time: the segmenters use every core already

    def detect(self, points: np.ndarray, pose=None, sensor=None):
        from sane.sensor import SensorProfile

        profile = None
        if sensor:
            try:
                profile = SensorProfile.from_dict(sensor)
            except InputError:
                profile = None  # another engine's profile: read the frame, as the platform does
        with self._lock:
            result = self._proposals.propose_frame(points, scorer=self.scorer, sensor=profile)
        return result.boxes, result.classes, result.scores, result.point_counts


def _json(obj, status: int = 200) -> Response:
    return Response(json.dumps(obj, allow_nan=False), status=status, mimetype="application/json")


class FetchError(Exception):
    """The points' URL could not be read (answered 502: the platform retries)."""


def _fetch(url: str) -> bytes:
    if not url.startswith(("http://", "https://")):
        raise ContractError(f"points url must be http(s), not {url[:20]!r}")
    try:
        with urllib.request.urlopen(url, timeout=FETCH_TIMEOUT) as resp:  # noqa: S310 - checked above
            return resp.read(MAX_REQUEST_BYTES + 1)
    except OSError as exc:  # URLError, HTTPError, time-outs
        raise FetchError(f"cannot fetch the points: {exc}") from None


class ModelServerApp:
    """The WSGI application: routes, the token check, and the contract's shapes."""

    def __init__(self, detector=None, token: str = "", name: str = "sane-reference"):
        self.detector = detector or ReferenceDetector()
        self.token = token
        self.name = name
        self.setups = 0

    def __call__(self, environ, start_response):
        request = Request(environ)
        request.max_content_length = MAX_REQUEST_BYTES
        try:
            response = self.route(request)
        except HTTPException as exc:
            response = _json({"error": exc.description}, exc.code or 500)
        return response(environ, start_response)

    def _authorised(self, request: Request) -> bool:
        if not self.token:
            return True
        given = request.headers.get("Authorization", "")
        return any(hmac.compare_digest(given, f"{kind} {self.token}") for kind in ("Token", "Bearer"))

    def route(self, request: Request) -> Response:
        path = request.path.rstrip("/") or "/"
        if path == "/health" and request.method == "GET":
            return _json({"status": "UP", "model_class": type(self.detector).__name__, "contract": CONTRACT_VERSION})
        if path not in ("/setup", "/predict"):
            return _json({"error": f"no route {request.method} {request.path}"}, 404)
        if request.method != "POST":
            return _json({"error": f"{path} takes POST"}, 405)
        if not self._authorised(request):
            return _json({"error": "missing or wrong token"}, 401)
        try:
            body = json.loads(request.get_data(cache=False).decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return _json({"error": f"request is not JSON: {exc}"}, 400)
        if not isinstance(body, dict):
            return _json({"error": "request is not a JSON object"}, 400)
        if body.get("contract", CONTRACT_VERSION) != CONTRACT_VERSION:
            return _json({"error": f"this server speaks {CONTRACT_VERSION}, not {body.get('contract')!r}"}, 400)
        if path == "/setup":
            self.setups += 1
            return _json({"model_version": self.detector.version, "contract": CONTRACT_VERSION})
        try:
            return _json(self.predict(body))
        except (ContractError, InputError) as exc:
            return _json({"error": str(exc)}, 400)
        except FetchError as exc:
            return _json({"error": str(exc)}, 502)

    def predict(self, body: dict) -> dict:
        tasks = body.get("tasks")
        if not isinstance(tasks, list) or not tasks:
            raise ContractError("request has no 'tasks' list")
        params = body.get("params") or {}
        wanted = set(params.get("classes") or [])
        threshold = float(params.get("score_threshold") or 0.0)
        results = []
        for n, task in enumerate(tasks):
            data = task.get("data") if isinstance(task, dict) else None
            if not isinstance(data, dict) or "points" not in data:
                raise ContractError(f"task {n} has no data.points")
            obj = data["points"]
            blob = _fetch(obj["url"]) if isinstance(obj, dict) and obj.get("url") else None
            points = decode_points(obj, blob)
            boxes, classes, scores, counts = self.detector.detect(points, data.get("pose"), data.get("sensor"))
            keep = [i for i, (c, s) in enumerate(zip(classes, scores))
                    if (not wanted or c in wanted) and float(s) >= threshold]
            found = regions(np.asarray(boxes).reshape(-1, 7)[keep], [classes[i] for i in keep],
                            [scores[i] for i in keep], [counts[i] for i in keep])
            results.append({"id": task.get("id"), "model_version": self.detector.version, "result": found,
                            "score": float(np.mean([r["value"]["score"] for r in found])) if found else 0.0})
        return {"contract": CONTRACT_VERSION, "model_version": self.detector.version, "results": results}


def create_app(scorer: str | None = None, segmenter_model: str | None = None, segmenter_loss: str | None = None,
               token: str | None = None) -> ModelServerApp:
    """The WSGI application (``gunicorn 'sane.serve:create_app()'``); unset options come from
    ``SANE_SERVE_SCORER``, ``SANE_SERVE_SEGMENTER_MODEL``, ``SANE_SERVE_SEGMENTER_LOSS``, ``SANE_SERVE_TOKEN``."""
    env = os.environ.get
    detector = ReferenceDetector(scorer or env("SANE_SERVE_SCORER") or None,
                                 segmenter_model or env("SANE_SERVE_SEGMENTER_MODEL") or None,
                                 segmenter_loss or env("SANE_SERVE_SEGMENTER_LOSS") or "ce")
    return ModelServerApp(detector, token if token is not None else env("SANE_SERVE_TOKEN", ""))


def main(argv=None) -> int:
    from werkzeug.serving import make_server

    parser = argparse.ArgumentParser(prog="python -m sane.serve", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=9090, help="0: any free port (printed)")
    parser.add_argument("--scorer", default=None, help="the proposals' scorer (default: the engine's)")
    parser.add_argument("--segmenter-model", default=None, help="a promoted segmenter's model file scores instead")
    parser.add_argument("--segmenter-loss", default="ce", help="that model's loss: ce or denoise")
    parser.add_argument("--token", default=None, help="require 'Authorization: Token T' (or SANE_SERVE_TOKEN)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    app = create_app(args.scorer, args.segmenter_model, args.segmenter_loss, args.token)
    server = make_server(args.host, args.port, app, threaded=True)
    print(f"sane.serve {app.detector.version} listening on http://{args.host}:{server.server_port}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
