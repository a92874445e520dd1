"""A small fake of Prolific's REST API for the tests, run as its own process on 127.0.0.1 (a free port).

    python -m tests.platform.fake_prolific --token T --hook-secret S [--fee-rate 0.333]

prints ``listening on http://127.0.0.1:PORT`` and serves, under ``/api/v1``, what the Prolific back end calls,
following the documented state machines (https://docs.prolific.com/api-reference):

- studies: ``POST /studies/`` makes a draft (UNPUBLISHED); ``POST /studies/{id}/transition/`` PUBLISH ->
  ACTIVE, PAUSE/START, STOP -> COMPLETED; ``GET /studies/`` (paged), ``GET /studies/{id}/``;
- submissions: a participant starting makes one ACTIVE; finishing at ``/submissions/complete?cc=CODE`` with the
  study's code makes it AWAITING REVIEW; ``POST /submissions/{id}/transition/`` APPROVE / REJECT (a category
  and a message of 100 characters or more) -> APPROVED / REJECTED, the same request again is ignored;
  ``GET /submissions/?study={id}`` (paged), ``GET /submissions/{id}/`` (with ``bonus_payments`` in cents);
- bonuses: ``POST /submissions/bonus-payments/`` sets one up (pays nothing), ``POST
  /bulk-bonus-payments/{id}/pay/`` pays it, **every time it is called** (as Prolific warns);
- webhooks: each submission status change is kept as a signed delivery (``X-Prolific-Request-Signature``:
  base64 HMAC-SHA256 of timestamp + body) for the test to hand to the platform.

Every ``/api/v1`` call needs ``Authorization: Token <token>`` (else 401). Controls for the tests (no token):
``POST /_fake/participant`` {study_id, participant_id} (a participant starts: their session id and the study
URL filled in), ``POST /_fake/fail`` {method, path, status | timeout, times, retry_after, after} (the next
matching calls fail; ``after``: the call is carried out first, then answered with the failure, an answer lost),
``GET /_fake/state``, ``GET /_fake/hooks``, ``POST /_fake/reset``.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import hmac
import json
import re
import secrets
import sys
import threading
import time
from datetime import UTC, datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

REJECTION_CATEGORIES = {"TOO_QUICKLY", "TOO_SLOWLY", "FAILED_INSTRUCTIONS", "INCOMP_LONGITUDINAL", "FAILED_CHECK",
                        "LOW_EFFORT", "MALINGERING", "NO_CODE", "BAD_CODE", "NO_DATA", "UNSUPP_DEVICE", "OTHER"}
STUDY_MOVES = {"PUBLISH": ({"UNPUBLISHED"}, "ACTIVE"), "PAUSE": ({"ACTIVE"}, "PAUSED"),
               "START": ({"PAUSED"}, "ACTIVE"), "STOP": ({"ACTIVE", "PAUSED"}, "COMPLETED")}
SUBMISSION_MOVES = {"APPROVE": "APPROVED", "REJECT": "REJECTED"}
REQUIRED_STUDY = ("name", "description", "external_study_url", "completion_codes", "total_available_places",
                  "estimated_completion_time", "reward")


def _now() -> str:
    return datetime.now(UTC).isoformat().replace("+00:00", "Z")


def _oid() -> str:
    return secrets.token_hex(12)  # Prolific's ids are 24 hex characters


class State:
    def __init__(self, token: str, hook_secret: str, fee_rate: float):
        self.token, self.hook_secret, self.fee_rate = token, hook_secret, fee_rate
        self.lock = threading.RLock()
        self.reset()

    def reset(self):
        self.studies: dict[str, dict] = {}
        self.submissions: dict[str, dict] = {}
        self.bonuses: dict[str, dict] = {}
        self.failures: list[dict] = []
        self.hooks: list[dict] = []
        self.calls: list[dict] = []

    def hook(self, sub: dict):
        body = json.dumps({"event_type": "submission.status.change", "resource_id": sub["id"],
                           "study_id": sub["study_id"], "status": sub["status"]}).encode()
        ts = str(int(time.time()))
        sig = base64.b64encode(hmac.new(self.hook_secret.encode(), ts.encode() + body, hashlib.sha256).digest())
        self.hooks.append({"headers": {"X-Prolific-Request-Signature": sig.decode(),
                                       "X-Prolific-Request-Timestamp": ts}, "body": body.decode()})


class Reply(Exception):
    def __init__(self, status: int, body=None, headers=None):
        self.status, self.body, self.headers = status, body, headers or {}


def error(status: int, detail) -> Reply:
    return Reply(status, {"error": {"status": status, "detail": detail}})


def page(rows: list[dict], query: dict, path: str, extra: str = "") -> dict:
    size = int(query.get("page_size", ["20"])[0])
    number = int(query.get("page", ["1"])[0])
    chunk = rows[(number - 1) * size:number * size]
    more = number * size < len(rows)
    nxt = {"href": f"{BASE}{path}?{extra}page={number + 1}&page_size={size}"} if more else {"href": None}
    return {"results": chunk, "_links": {"next": nxt}, "meta": {"count": len(rows)}}


BASE = ""  # http://127.0.0.1:PORT/api/v1, set at start


class Handler(BaseHTTPRequestHandler):
    state: State
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):  # quiet
        pass

    def _body(self) -> dict:
        n = int(self.headers.get("Content-Length") or 0)
        raw = self.rfile.read(n) if n else b""
        if not raw:
            return {}
        try:
            value = json.loads(raw)
        except ValueError:
            raise error(400, "the body is not JSON") from None
        return value if isinstance(value, dict) else {}

    def _send(self, status: int, body, headers=None):
        data = b"" if body is None else (body.encode() if isinstance(body, str) else json.dumps(body).encode())
        try:
            self.send_response(status)
            ctype = "text/html" if isinstance(body, str) else "application/json"
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(data)))
            for k, v in (headers or {}).items():
                self.send_header(k, v)
            self.end_headers()
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):  # the client gave up (a time-out test)
            pass

    def _handle(self, method: str):
        parts = urlsplit(self.path)
        path, query = parts.path, parse_qs(parts.query)
        try:
            body = self._body()
        except Reply as reply:
            return self._send(reply.status, reply.body)
        st = self.state
        if path.startswith("/_fake/"):
            with st.lock:
                try:
                    result = self.control(method, path, body)
                except Reply as reply:
                    return self._send(reply.status, reply.body)
            return self._send(200, result)
        if path == "/submissions/complete":
            with st.lock:
                try:
                    return self._send(200, self.complete(query))
                except Reply as reply:
                    return self._send(reply.status, reply.body)
        if not path.startswith("/api/v1/"):
            return self._send(404, {"error": {"detail": "not found"}})
        api_path = path[len("/api/v1"):]
        rule = None
        with st.lock:
            st.calls.append({"method": method, "path": api_path, "body": body})
            for r in st.failures:
                if r["times"] > 0 and r["method"] == method and re.fullmatch(r["path"], api_path):
                    r["times"] -= 1
                    rule = r
                    break
        if rule is not None and not rule.get("after"):
            return self._fail(rule)
        if self.headers.get("Authorization") != f"Token {st.token}":
            return self._send(401, {"error": {"status": 401, "detail": "Invalid token."}})
        with st.lock:
            try:
                status, result = self.api(method, api_path, query, body)
            except Reply as reply:
                status, result = reply.status, reply.body
        if rule is not None:  # carried out, but the answer is lost
            return self._fail(rule)
        return self._send(status, result)

    def _fail(self, rule: dict):
        if rule.get("timeout"):
            time.sleep(float(rule["timeout"]))
            return self._send(504, {"error": {"detail": "late"}})
        headers = {"Retry-After": str(rule["retry_after"])} if rule.get("retry_after") is not None else {}
        details = {401: "Invalid token.", 403: "You do not have permission to perform this action.",
                   404: "Not found.", 429: "Request was throttled."}
        return self._send(rule["status"], {"error": {"status": rule["status"],
                                                     "detail": details.get(rule["status"], "Server error")}},
                          headers)

    def do_GET(self):  # noqa: N802
        self._handle("GET")

    def do_POST(self):  # noqa: N802
        self._handle("POST")

    def do_PATCH(self):  # noqa: N802
        self._handle("PATCH")

    # --- the API ------------------------------------------------------------------------------------
    def api(self, method: str, path: str, query: dict, body: dict):
        st = self.state
        if method == "GET" and path == "/users/me/":
            return 200, {"id": "researcher", "email": "pm@example.org"}
        if method == "POST" and path == "/studies/":
            missing = [k for k in REQUIRED_STUDY if not body.get(k)]
            if missing:
                raise error(400, {k: ["This field is required."] for k in missing})
            if body.get("prolific_id_option") == "url_parameters" and "{{%PROLIFIC_PID%}}" not in \
                    body["external_study_url"]:
                raise error(400, {"external_study_url": ["The URL must carry {{%PROLIFIC_PID%}}."]})
            for code in body["completion_codes"]:
                if not code.get("code") or not code.get("code_type") or not code.get("actions"):
                    raise error(400, {"completion_codes": ["code, code_type and actions are required."]})
            study = {**body, "id": _oid(), "status": "UNPUBLISHED", "date_created": _now(),
                     "places_taken": 0}
            st.studies[study["id"]] = study
            return 201, study
        if method == "GET" and path == "/studies/":
            return 200, page(list(st.studies.values()), query, path)
        if method == "GET" and path == "/submissions/":
            study = (query.get("study") or [""])[0]
            if not study:
                raise error(400, {"study": ["A study id is required."]})
            rows = [s for s in st.submissions.values() if s["study_id"] == study]
            return 200, page(rows, query, path, extra=f"study={study}&")
        m = re.fullmatch(r"/studies/(\w+)/(transition/|submissions/)?", path)
        if m:
            study = st.studies.get(m.group(1))
            if study is None:
                raise error(404, "Not found.")
            if method == "GET" and m.group(2) is None:
                return 200, study
            if method == "GET" and m.group(2) == "submissions/":
                rows = [s for s in st.submissions.values() if s["study_id"] == study["id"]]
                return 200, page(rows, query, path)
            if method == "POST" and m.group(2) == "transition/":
                action = body.get("action", "")
                if action not in STUDY_MOVES:
                    raise error(400, {"action": [f"{action!r} is not a valid choice."]})
                sources, target = STUDY_MOVES[action]
                if study["status"] not in sources:
                    raise error(400, f"A study in status {study['status']} cannot {action}.")
                study["status"] = target
                return 200, study
        m = re.fullmatch(r"/submissions/(\w+)/(transition/)?", path)
        if m and m.group(1) != "bonus-payments":
            sub = st.submissions.get(m.group(1))
            if sub is None:
                raise error(404, "Not found.")
            if method == "GET" and m.group(2) is None:
                return 200, sub
            if method == "POST" and m.group(2):
                action = body.get("action", "")
                target = SUBMISSION_MOVES.get(action)
                if target is None:
                    raise error(400, {"action": [f"{action!r} is not a valid choice."]})
                if sub["status"] == target:
                    return 200, sub  # the same request twice: ignored
                if sub["status"] != "AWAITING REVIEW":
                    raise error(400, f"A submission in status {sub['status']} cannot be moved to {target}.")
                if action == "REJECT":
                    if body.get("rejection_category") not in REJECTION_CATEGORIES:
                        raise error(400, {"rejection_category": ["A valid category is required."]})
                    if len(body.get("message") or "") < 100:
                        raise error(400, {"message": ["Ensure this field has at least 100 characters."]})
                sub["status"] = target
                st.hook(sub)
                return 200, sub
        if method == "POST" and path == "/submissions/bonus-payments/":
            study = st.studies.get(body.get("study_id") or "")
            if study is None:
                raise error(400, {"study_id": ["Unknown study."]})
            rows = []
            for line in (body.get("csv_bonuses") or "").strip().splitlines():
                who, _, amount = line.partition(",")
                sub = next((s for s in st.submissions.values() if s["study_id"] == study["id"]
                            and who.strip() in (s["id"], s["participant_id"])), None)
                if sub is None:
                    raise error(400, {"csv_bonuses": [f"{who.strip()} did not take part in the study."]})
                try:
                    cents = int(round(float(amount) * 100))
                except ValueError:
                    raise error(400, {"csv_bonuses": [f"{amount!r} is not an amount."]}) from None
                rows.append((sub["id"], cents))
            if not rows:
                raise error(400, {"csv_bonuses": ["No bonuses."]})
            amount = sum(c for _, c in rows)
            fees = int(round(amount * st.fee_rate))
            bonus = {"id": _oid(), "study": study["id"], "amount": amount, "fees": fees,
                     "total_amount": amount + fees, "rows": rows, "pay_calls": 0}
            st.bonuses[bonus["id"]] = bonus
            return 201, {k: v for k, v in bonus.items() if k not in ("rows", "pay_calls")}
        m = re.fullmatch(r"/bulk-bonus-payments/(\w+)/pay/", path)
        if m and method == "POST":
            bonus = st.bonuses.get(m.group(1))
            if bonus is None:
                raise error(404, "Not found.")
            bonus["pay_calls"] += 1  # not idempotent: each call pays
            for sub_id, cents in bonus["rows"]:
                st.submissions[sub_id]["bonus_payments"].append(cents)
            return 202, {}
        raise error(404, "Not found.")

    # --- the participant's side ---------------------------------------------------------------------
    def complete(self, query: dict) -> str:
        """A participant's browser lands on Prolific with the completion code (their login: a header here)."""
        st = self.state
        code = (query.get("cc") or [""])[0]
        pid = self.headers.get("X-Fake-Participant", "")
        mine = [s for s in st.submissions.values() if s["participant_id"] == pid and s["status"] == "ACTIVE"]
        for sub in mine:
            study = st.studies[sub["study_id"]]
            if code in [c["code"] for c in study["completion_codes"]]:
                sub.update(status="AWAITING REVIEW", entered_code=code, completed_at=_now())
                st.hook(sub)
                return f"<p>completed {sub['id']}</p>"
        raise error(400, f"no active submission of {pid!r} takes the code {code!r}")

    def control(self, method: str, path: str, body: dict):
        st = self.state
        if path == "/_fake/reset":
            st.reset()
            return {}
        if path == "/_fake/state":
            return {"studies": st.studies, "submissions": st.submissions, "calls": st.calls,
                    "bonuses": {k: {**v, "rows": [list(r) for r in v["rows"]]} for k, v in st.bonuses.items()}}
        if path == "/_fake/hooks":
            return {"hooks": st.hooks}
        if path == "/_fake/fail":
            st.failures.append({"method": body.get("method", "POST"), "path": body["path"],
                                "status": int(body.get("status", 500)), "times": int(body.get("times", 1)),
                                "retry_after": body.get("retry_after"), "timeout": body.get("timeout"),
                                "after": bool(body.get("after"))})
            return {"failures": len(st.failures)}
        if path == "/_fake/participant":
            study = st.studies.get(body.get("study_id") or "")
            if study is None or study["status"] != "ACTIVE":
                raise error(400, "the study is not active")
            taken = [s for s in st.submissions.values() if s["study_id"] == study["id"]
                     and s["status"] not in ("RETURNED", "TIMED-OUT", "REJECTED")]
            if len(taken) >= study["total_available_places"]:
                raise error(400, "the study is full")
            pid = body["participant_id"]
            if any(s["participant_id"] == pid for s in taken):
                raise error(400, "this participant already took part")
            sub = {"id": _oid(), "study_id": study["id"], "participant_id": pid, "status": "ACTIVE",
                   "started_at": _now(), "completed_at": None, "entered_code": None, "bonus_payments": []}
            st.submissions[sub["id"]] = sub
            url = study["external_study_url"].replace("{{%PROLIFIC_PID%}}", pid) \
                .replace("{{%STUDY_ID%}}", study["id"]).replace("{{%SESSION_ID%}}", sub["id"])
            return {"session_id": sub["id"], "url": url}
        raise error(404, "no such control")


def main(argv=None):
    global BASE
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--token", required=True)
    parser.add_argument("--hook-secret", default="")
    parser.add_argument("--fee-rate", type=float, default=0.333)
    args = parser.parse_args(argv)
    Handler.state = State(args.token, args.hook_secret, args.fee_rate)
    server = ThreadingHTTPServer(("127.0.0.1", args.port), Handler)
    server.daemon_threads = True
    BASE = f"http://127.0.0.1:{server.server_port}/api/v1"
    print(f"listening on http://127.0.0.1:{server.server_port}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
