"""The platform's side of the contract over HTTP (the standard library's urllib: no new dependency).

``ModelServerClient`` calls ``/health``, ``/setup`` and ``/predict`` with a time-out per call,
retries what may pass (a refused connection, a time-out, a 5xx or 429) with a growing pause, never
what will not (a 4xx, a broken answer), and lets at most ``max_concurrent`` calls to one server run
at once in this process. Every failure is a ``ModelServerError`` whose ``status`` names what the
project manager sees (``down``, ``timeout``, ``error``, ``refused``) and whose message never holds
the token (it travels only in the Authorization header and is never logged).
"""

from __future__ import annotations

import json
import logging
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass

from sane.errors import SaneError
from sane.modelserver.contract import (
    CONTRACT_VERSION,
    MAX_RESPONSE_BYTES,
    ContractError,
    Prediction,
    build_predict_request,
    parse_json,
    parse_predict_response,
)

log = logging.getLogger(__name__)

DOWN, TIMEOUT, ERROR, REFUSED = "down", "timeout", "error", "refused"
RETRIED = (DOWN, TIMEOUT, ERROR)

_semaphores: dict[tuple[str, int], threading.BoundedSemaphore] = {}
_semaphores_lock = threading.Lock()


class ModelServerError(SaneError):
    """A call that failed: ``status`` is one of down, timeout, error (5xx), refused (a 4xx or an
    answer that breaks the contract); ``reason`` says why."""

    def __init__(self, status: str, reason: str = ""):
        self.status = status
        self.reason = reason
        super().__init__(status, reason)  # both in args: Celery rebuilds the error from them

    def __str__(self) -> str:
        return f"{self.status}: {self.reason}"


def _semaphore(url: str, limit: int) -> threading.BoundedSemaphore:
    with _semaphores_lock:
        key = (url, limit)
        if key not in _semaphores:
            _semaphores[key] = threading.BoundedSemaphore(max(1, limit))
        return _semaphores[key]


@dataclass
class ModelServerClient:
    url: str
    token: str = ""
    timeout: float = 30.0  # seconds per call (connect and each read)
    retries: int = 2  # further tries after the first, for what may pass
    backoff: float = 0.5  # seconds before the first retry, doubled each time
    max_concurrent: int = 4  # calls to this server at once, in this process
    name: str = ""

    def __repr__(self) -> str:  # never the token
        return f"ModelServerClient({self.name or self.url!r})"

    def _request(self, method: str, path: str, body: dict | None = None) -> dict:
        data = None if body is None else json.dumps(body, allow_nan=False).encode("utf-8")
        headers = {"Accept": "application/json"}
        if data is not None:
            headers["Content-Type"] = "application/json"
        if self.token:
            headers["Authorization"] = f"Token {self.token}"
        req = urllib.request.Request(self.url.rstrip("/") + path, data=data, method=method, headers=headers)
        last = None
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.backoff * (2 ** (attempt - 1)))
            try:
                with _semaphore(self.url, self.max_concurrent):
                    return self._once(req)
            except ModelServerError as exc:
                last = exc
                if exc.status not in RETRIED:
                    raise
                log.warning("model server %s %s %s failed (try %d of %d): %s", self.name or self.url, method,
                            path, attempt + 1, self.retries + 1, exc.reason)
        raise ModelServerError(last.status, f"{last.reason} ({self.retries + 1} tries)")

    def _once(self, req) -> dict:
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:  # noqa: S310 - a registered http(s) URL
                body = resp.read(MAX_RESPONSE_BYTES + 1)
                ctype = resp.headers.get("Content-Type")
        except urllib.error.HTTPError as exc:
            detail = _detail(exc)
            if exc.code >= 500 or exc.code == 429:
                raise ModelServerError(ERROR, f"{req.full_url} answered HTTP {exc.code}{detail}") from None
            raise ModelServerError(REFUSED, f"{req.full_url} answered HTTP {exc.code}{detail}") from None
        except TimeoutError:
            raise ModelServerError(TIMEOUT, f"{req.full_url} did not answer within {self.timeout:g} s") from None
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise ModelServerError(TIMEOUT, f"{req.full_url} did not answer within {self.timeout:g} s") from None
            raise ModelServerError(DOWN, f"cannot reach {req.full_url}: {exc.reason}") from None
        except (ConnectionError, OSError) as exc:
            raise ModelServerError(DOWN, f"cannot reach {req.full_url}: {exc}") from None
        if len(body) > MAX_RESPONSE_BYTES:
            raise ModelServerError(REFUSED, f"{req.full_url} answered more than {MAX_RESPONSE_BYTES} bytes")
        try:
            return parse_json(body, ctype)
        except ContractError as exc:
            raise ModelServerError(REFUSED, f"{req.full_url}: {exc.reason}") from None

    def health(self) -> dict:
        """``GET /health``: the server's ``{"status": "UP", ...}``; anything else raises."""
        answer = self._request("GET", "/health")
        if str(answer.get("status", "")).upper() != "UP":
            raise ModelServerError(DOWN, f"health says {answer.get('status')!r}, not 'UP'")
        return answer

    def setup(self, project: str = "", classes=None) -> dict:
        """``POST /setup``: tells the server the project and its classes; answers its ``model_version``."""
        answer = self._request("POST", "/setup", {"contract": CONTRACT_VERSION, "project": project,
                                                  "classes": list(classes or [])})
        version = answer.get("model_version")
        if not isinstance(version, str) or not version.strip():
            raise ModelServerError(REFUSED, "setup answered no model_version string")
        if answer.get("contract", CONTRACT_VERSION) != CONTRACT_VERSION:
            raise ModelServerError(REFUSED, f"server speaks {answer.get('contract')!r}, not {CONTRACT_VERSION!r}")
        return answer

    def predict(self, tasks: list[dict], classes=None, score_threshold: float = 0.0,
                model_version: str = "") -> list[Prediction]:
        """``POST /predict`` for ``tasks`` (``build_predict_request``); the validated predictions."""
        answer = self._request("POST", "/predict", build_predict_request(tasks, classes, score_threshold,
                                                                         model_version))
        try:
            return parse_predict_response(answer, [str(t["id"]) for t in tasks], classes, score_threshold)
        except ContractError as exc:
            raise ModelServerError(REFUSED, f"broken answer: {exc.reason}") from None


def _detail(exc: urllib.error.HTTPError) -> str:
    try:
        text = exc.read(300).decode("utf-8", "replace").strip()
    except Exception:  # noqa: BLE001 - the status is what matters
        return ""
    return f": {text[:200]}" if text else ""
