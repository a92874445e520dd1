"""The simulated worker's HTTP client: Python's standard library, one cookie jar per worker (one browser).

A 3xx answer is returned as it is (the caller reads ``Location``, as the start link's redirect must be
read), never followed. ``record=True`` keeps every body the client read, so a test can check what a
worker was ever sent.
"""

from __future__ import annotations

import http.cookiejar
import json
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field

DEFAULT_TIMEOUT_S = 600.0  # a submit runs the task's QA in the request when it completes the task
MAX_THROTTLED_WAITS = 20  # a 429 is waited out (Retry-After) this many times, then it is an error


class SimulationError(Exception):
    """The simulated crowd cannot go on: a refused request, a page it cannot read, a bad setup."""


class ApiError(SimulationError):
    """The server answered with an error status."""

    def __init__(self, method: str, url: str, status: int, body: bytes):
        self.status = status
        self.body = body
        try:
            detail = json.loads(body.decode("utf-8")).get("detail", "")
        except (ValueError, AttributeError, UnicodeDecodeError):
            detail = body[:300].decode("utf-8", "replace")
        self.detail = str(detail)
        super().__init__(f"{method} {url}: HTTP {status} {self.detail}".strip())


@dataclass
class Response:
    status: int
    headers: dict
    body: bytes

    def json(self):
        return json.loads(self.body.decode("utf-8")) if self.body else None

    def text(self) -> str:
        return self.body.decode("utf-8", "replace")


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, req, fp, code, msg, headers, newurl):
        return None  # urllib then raises HTTPError with the 3xx answer: read as a Response


@dataclass
class HttpClient:
    """``server``: the site's base URL (``http://host:port``). Paths starting with "/" are joined to it."""

    server: str
    timeout: float = DEFAULT_TIMEOUT_S
    record: bool = False
    bodies: list = field(default_factory=list)  # (method, path, status, content type, body) when recording

    def __post_init__(self):
        self.server = self.server.rstrip("/")
        self.cookies = http.cookiejar.CookieJar()
        self.opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(self.cookies), _NoRedirect())

    def url(self, path: str) -> str:
        return path if "://" in path else self.server + path

    def cookie(self, name: str) -> str:
        return next((c.value for c in self.cookies if c.name == name), "")

    def request(self, method: str, path: str, *, json_body=None, form: dict | None = None,
                headers: dict | None = None) -> Response:
        """One request; any status comes back as a Response (the caller decides what is an error)."""
        data, hdrs = None, {"Accept": "application/json", **(headers or {})}
        if json_body is not None:
            data = json.dumps(json_body).encode("utf-8")
            hdrs["Content-Type"] = "application/json"
        elif form is not None:
            data = urllib.parse.urlencode(form).encode("utf-8")
            hdrs["Content-Type"] = "application/x-www-form-urlencoded"
        req = urllib.request.Request(self.url(path), data=data, method=method, headers=hdrs)
        try:
            with self.opener.open(req, timeout=self.timeout) as res:
                out = Response(res.status, dict(res.headers.items()), res.read())
        except urllib.error.HTTPError as exc:  # 3xx (not followed) and 4xx/5xx
            out = Response(exc.code, dict(exc.headers.items()) if exc.headers else {}, exc.read() or b"")
        except urllib.error.URLError as exc:
            raise SimulationError(f"{method} {self.url(path)}: the server cannot be reached ({exc.reason})") from None
        if self.record:
            self.bodies.append((method, path, out.status, out.headers.get("Content-Type", ""), out.body))
        return out

    def checked(self, method: str, path: str, **kwargs) -> Response:
        """A request whose answer must be 2xx; ApiError otherwise. A 429 (the API's rate limits) is
        waited out as its Retry-After says, as the browser's queue backs off: a simulated worker is
        faster than a person, not exempt."""
        out = self.request(method, path, **kwargs)
        for _ in range(MAX_THROTTLED_WAITS):
            if out.status != 429:
                break
            time.sleep(min(60.0, max(1.0, float(out.headers.get("Retry-After") or 1))))
            out = self.request(method, path, **kwargs)
        if not 200 <= out.status < 300:
            raise ApiError(method, self.url(path), out.status, out.body)
        return out
