"""What a simulated worker's browser does before the tool runs: open the start link, start, load the tool.

- ``GET /crowd/start/<slug>/?pid=<participant id>``: the start page (its form carries the CSRF token,
  the cookie jar gets ``csrftoken``);
- ``POST`` the form (``csrfmiddlewaretoken``, ``pid``): the crowd makes (or resumes) the worker and
  its assignment and redirects to the signed annotation link ``/annotate/<signed>/`` (or to the
  completion page when the assignment was submitted already);
- ``GET /annotate/<signed>/``: the tool's page; its ``sane-config`` JSON names the assignment, its API
  root and the capability (the signed value) that every API call sends in ``X-Sane-Capability``.

``ToolApi`` is ``static/common/api.js``: paths relative to the assignment's API root, the capability
header, JSON in and out, the points as bytes.
"""

from __future__ import annotations

import html
import json
import re
import urllib.parse
from dataclasses import dataclass

from workers.simulated.client import ApiError, HttpClient, SimulationError

_CONFIG = re.compile(r'<script id="sane-config" type="application/json">(.*?)</script>', re.S)
_CSRF = re.compile(r'name="csrfmiddlewaretoken" value="([^"]+)"')


class NotStarted(SimulationError):
    """The start link gave this worker no assignment to work on (full, over a limit, submitted, closed)."""


@dataclass
class Started:
    assignment: int  # the assignment's id (the page's config)
    api: str  # its API root, ending with "/"
    capability: str
    header: str  # the capability header's name
    link: str  # the signed annotation link the worker was sent to


def _path(url: str) -> str:
    parts = urllib.parse.urlsplit(url)
    return parts.path + (f"?{parts.query}" if parts.query else "")


def start(client: HttpClient, start_url: str, pid: str) -> Started:
    """Enrol through a built-in start link as participant ``pid``; NotStarted when no work came of it."""
    page_path = _path(start_url)
    query = urllib.parse.urlencode({"pid": pid})
    page = client.request("GET", f"{page_path}{'&' if '?' in page_path else '?'}{query}",
                          headers={"Accept": "text/html"})
    if page.status != 200:
        raise NotStarted(f"start page answered HTTP {page.status}")
    token = _CSRF.search(page.text())
    if token is None:
        raise NotStarted("the start page offers no Start button (this task is no longer offered)")
    posted = client.request("POST", page_path, form={"csrfmiddlewaretoken": html.unescape(token.group(1)), "pid": pid},
                            headers={"Accept": "text/html", "Referer": client.url(page_path)})
    if posted.status in (403, 409):
        reason = re.search(r'id="refused-reason">(.*?)<', posted.text(), re.S)
        raise NotStarted(html.unescape(reason.group(1)).strip() if reason else f"refused (HTTP {posted.status})")
    if posted.status != 302 or not posted.headers.get("Location"):
        raise SimulationError(f"starting {page_path} answered HTTP {posted.status}, not a redirect")
    link = _path(posted.headers["Location"])
    if not link.startswith("/annotate/"):
        raise NotStarted(f"the start link sent this worker to {link.split('/')[1:3]} (submitted already?)")
    tool = client.request("GET", link, headers={"Accept": "text/html"})
    if tool.status != 200:
        raise NotStarted(f"the annotation page answered HTTP {tool.status}")
    found = _CONFIG.search(tool.text())
    if found is None:
        raise SimulationError(f"the annotation page {link} has no sane-config")
    cfg = json.loads(found.group(1))  # json_script escapes <, > and & inside the JSON
    if not cfg.get("capability"):
        raise SimulationError("the annotation page gave no capability")
    return Started(int(cfg["assignment"]), cfg["api"], cfg["capability"], cfg["capabilityHeader"], link)


class ToolApi:
    """The tool's API client (``static/common/api.js``) for one assignment."""

    def __init__(self, client: HttpClient, started: Started):
        self.client = client
        self.base = started.api if started.api.endswith("/") else started.api + "/"
        self.headers = {started.header: started.capability}

    def _path(self, path: str) -> str:
        return path if path.startswith("/") else self.base + path

    def get(self, path: str):
        return self.client.checked("GET", self._path(path), headers=self.headers).json()

    def post(self, path: str, body=None):
        return self.client.checked("POST", self._path(path), json_body={} if body is None else body,
                                   headers=self.headers).json()

    def patch(self, path: str, body):
        return self.client.checked("PATCH", self._path(path), json_body=body, headers=self.headers).json()

    def points(self, path: str) -> bytes:
        """The frame's payload bytes (gzip, ``sane.payload``)."""
        out = self.client.checked("GET", self._path(path), headers={**self.headers, "Accept": "*/*"})
        return out.body


__all__ = ["ApiError", "NotStarted", "Started", "ToolApi", "start"]
