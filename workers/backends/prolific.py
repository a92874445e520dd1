"""Prolific (https://docs.prolific.com/api-reference) through its REST API, on ``requests``.

A study per publication (one task's assignments are the study's places). The participant opens the study
URL, which carries Prolific's ``{{%PROLIFIC_PID%}}``, ``{{%STUDY_ID%}}`` and ``{{%SESSION_ID%}}`` into our
start page; the session id is the submission id every later call names. On submit the worker is sent back to
Prolific with the study's completion code; the code's action is ``MANUALLY_REVIEW``, so QA decides.

Calls used (all under ``PROLIFIC_API_URL``, ``Authorization: Token $PROLIFIC_TOKEN``):

- ``POST /studies/`` (a draft, status UNPUBLISHED), ``POST /studies/{id}/transition/ {"action": "PUBLISH"}``,
  ``GET /studies/`` (a retry finds the draft by its ``internal_name``), ``POST .. {"action": "STOP"}``;
- ``GET /submissions/?study={id}`` (all pages), ``GET /submissions/{id}/``,
  ``POST /submissions/{id}/transition/`` (APPROVE, or REJECT with ``rejection_category`` and a message of at
  least 100 characters; Prolific documents this call as idempotent);
- ``POST /submissions/bonus-payments/`` (set up, pays nothing) then ``POST /bulk-bonus-payments/{id}/pay/``,
  which is **not idempotent**: ``workers.actions.decisions`` records the set-up id and the moment of the pay
  call before making it, and never makes it twice.

Error policy: 401 (bad token) is a ``CrowdConfigError``; 400/403/404 are ``CrowdRequestError`` with
Prolific's own message; 429 waits ``Retry-After`` (up to ``PROLIFIC_MAX_RETRY_WAIT_S``, a bounded number of
times) then says when to try again; 5xx is retried only for calls safe to repeat; a time-out or an
unreachable API is ``CrowdUnavailable``. Every error's ``code`` says whether the call may have been carried
out (``processed_maybe``), which is what the pay-once rule needs.
"""

from __future__ import annotations

import json
import logging
import time
from datetime import datetime
from urllib.parse import urlencode

from django.utils.crypto import salted_hmac

from workers import conf
from workers.backends.base import CrowdBackend, Published, PublishSpec, RemoteAssignment, cents_to_dollars
from workers.errors import CrowdConfigError, CrowdError, CrowdRequestError, CrowdServiceError, CrowdUnavailable

log = logging.getLogger(__name__)

# Prolific's submission statuses -> the words the rest of the crowd code uses (MTurk's)
STATUS_WORDS = {"AWAITING REVIEW": "Submitted", "APPROVED": "Approved", "REJECTED": "Rejected"}
MIN_REJECTION_MESSAGE = 100  # Prolific: "It must be at least 100 chars long."
PAGE_SIZE = 200
URL_PARAMETERS = {"PROLIFIC_PID": "{{%PROLIFIC_PID%}}", "STUDY_ID": "{{%STUDY_ID%}}",
                  "SESSION_ID": "{{%SESSION_ID%}}"}
# codes on errors where the request may have been carried out at Prolific (an answer never came, or a 5xx)
MAYBE_PROCESSED = {"timeout", "http-5xx", "closed"}


def completion_code(request_token: str) -> str:
    """The study's completion code: stable across retries of one publication, not guessable from its link."""
    return "SANE" + salted_hmac("sane.prolific.completion", request_token).hexdigest()[:8].upper()


def study_url(start_url: str) -> str:
    """Our start page with Prolific's placeholders as query parameters (Prolific fills them per participant)."""
    joiner = "&" if "?" in start_url else "?"
    return start_url + joiner + "&".join(f"{k}={v}" for k, v in URL_PARAMETERS.items())


def processed_maybe(exc: CrowdError) -> bool:
    """Whether the failed call may nevertheless have been carried out (so it must not simply be repeated)."""
    return exc.code in MAYBE_PROCESSED


def _parse_time(value):
    if not value:
        return None
    try:
        return datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    except ValueError:
        return None


class ProlificClient:
    """The one place that talks to Prolific: one ``requests.Session``, the token in its header only."""

    def __init__(self, token: str | None = None, base_url: str | None = None, timeout_s: float | None = None,
                 retries: int | None = None, max_wait_s: float | None = None, sleep=time.sleep):
        import requests  # loads only when Prolific is used

        self._requests = requests
        token = conf.prolific_token() if token is None else token
        self.base_url = (base_url or conf.prolific_api_url()).rstrip("/")
        self.timeout_s = conf.prolific_timeout_s() if timeout_s is None else float(timeout_s)
        self.retries = conf.prolific_retries() if retries is None else int(retries)
        self.max_wait_s = conf.prolific_max_wait_s() if max_wait_s is None else float(max_wait_s)
        self.sleep = sleep
        self.session = requests.Session()
        self._has_token = bool(token)
        if token:
            self.session.headers["Authorization"] = f"Token {token}"
        self.session.headers["Accept"] = "application/json"

    def __repr__(self) -> str:  # never the token
        return f"ProlificClient({self.base_url})"

    @staticmethod
    def _detail(response) -> str:
        try:
            body = response.json()
        except ValueError:
            return (response.text or "").strip()[:300]
        if isinstance(body, dict):
            err = body.get("error", body)
            if isinstance(err, dict):
                detail = err.get("detail") or err.get("title") or err
                return detail if isinstance(detail, str) else json.dumps(detail)[:300]
            return str(err)[:300]
        return json.dumps(body)[:300]

    def call(self, method: str, path: str, what: str, body: dict | None = None, params: dict | None = None,
             repeatable: bool = False) -> dict:
        """One API call; ``repeatable``: safe to send again after a 5xx (GETs, idempotent transitions)."""
        if not self._has_token:
            raise CrowdConfigError("no Prolific API token: set PROLIFIC_TOKEN in the server's environment "
                                   "(Prolific > API tokens); it is never stored in the database")
        url = self.base_url + path + (("?" + urlencode(params)) if params else "")
        req = self._requests
        for attempt in range(self.retries + 1):
            try:
                response = self.session.request(method, url, json=body, timeout=self.timeout_s)
            except req.exceptions.ConnectTimeout as exc:
                raise CrowdUnavailable(f"Prolific did not answer in time to {what} (could not connect within "
                                       f"{self.timeout_s:g} s): nothing was done; try again later",
                                       code="connect") from exc
            except req.exceptions.Timeout as exc:
                raise CrowdUnavailable(f"Prolific did not answer within {self.timeout_s:g} s to {what}: it may or "
                                       "may not have been done; a retry looks it up first", code="timeout") from exc
            except req.exceptions.ConnectionError as exc:
                closed = "Connection aborted" in str(exc) or "RemoteDisconnected" in str(exc)
                raise CrowdUnavailable(f"Prolific's API at {self.base_url} could not be reached to {what}: "
                                       f"{exc.__class__.__name__}", code="closed" if closed else "connect") from exc
            status = response.status_code
            if status < 400:
                if status == 204 or not response.content:
                    return {}
                try:
                    return response.json()
                except ValueError as exc:
                    raise CrowdServiceError(f"Prolific answered {what} with something that is not JSON",
                                            code="http-5xx") from exc
            detail = self._detail(response)
            if status == 429:
                wait = _retry_after(response.headers.get("Retry-After"))
                if attempt < self.retries and wait <= self.max_wait_s:
                    log.warning("Prolific 429 on %s: waiting %.0f s (try %d of %d)", what, wait, attempt + 1,
                                self.retries)
                    self.sleep(wait)
                    continue
                raise CrowdServiceError(f"Prolific is limiting requests (429) to {what}: nothing was done; try "
                                        f"again in {wait:.0f} s", code="http-429")
            if status >= 500:
                if repeatable and attempt < self.retries:
                    log.warning("Prolific %s on %s: retry %d of %d", status, what, attempt + 1, self.retries)
                    self.sleep(min(self.max_wait_s, 0.5 * (2 ** attempt)))
                    continue
                raise CrowdServiceError(f"Prolific failed ({status}) to {what}" + (f": {detail}" if detail else "")
                                        + ("" if repeatable else "; it may or may not have been done, a retry "
                                           "looks it up first"), code="http-5xx")
            if status == 401:
                raise CrowdConfigError(f"Prolific refused the API token (401) to {what}: set PROLIFIC_TOKEN to a "
                                       "valid token of the workspace", code="http-401")
            if status == 403:
                raise CrowdRequestError(f"Prolific forbids this token to {what} (403): {detail or 'no permission'}"
                                        " (is the token from the workspace that owns the study?)", code="http-403")
            if status == 404:
                raise CrowdRequestError(f"Prolific has no such thing (404) to {what}: {detail or path}",
                                        code="http-404")
            raise CrowdRequestError(f"Prolific refused to {what} ({status}): {detail}", code=f"http-{status}")
        raise AssertionError("unreachable")  # the loop always returns or raises


def _retry_after(value) -> float:
    try:
        return max(0.0, float(value))
    except (TypeError, ValueError):
        return 60.0


class ProlificBackend(CrowdBackend):
    name = "prolific"
    two_step_bonus = True  # set up, then pay once (workers.actions.decisions records both)

    def __init__(self, client: ProlificClient | None = None, fee_rate: float | None = None):
        self.client = client
        self.fee_rate = fee_rate

    def _client(self) -> ProlificClient:
        if self.client is None:
            self.client = ProlificClient()
        return self.client

    # --- cost ---------------------------------------------------------------------------------------
    def fee_cents(self, reward_cents: int, max_assignments: int) -> int:
        if self.fee_rate is None:
            return 0  # the plan warns and publishing refuses until the policy has the rate
        return int(round(reward_cents * float(self.fee_rate)))

    # --- publishing ---------------------------------------------------------------------------------
    def study_body(self, spec: PublishSpec) -> dict:
        if not spec.start_url.lower().startswith("https://") and not conf.setting_bool("PROLIFIC_ALLOW_HTTP",
                                                                                        False):
            raise CrowdConfigError(f"Prolific sends participants to a public https:// page; the start page is "
                                   f"{spec.start_url!r} (set SANE_SITE_URL to the public https:// address)")
        minutes = spec.estimated_minutes or max(1, spec.assignment_duration_s // 180)
        return {
            "name": spec.title,
            "internal_name": spec.annotation,  # our own reference: a retry finds the study by it
            "description": spec.description,
            "external_study_url": study_url(spec.start_url),
            "prolific_id_option": "url_parameters",
            "completion_codes": [{"code": completion_code(spec.request_token), "code_type": "COMPLETED",
                                  "actions": [{"action": "MANUALLY_REVIEW"}]}],
            "total_available_places": int(spec.max_assignments),
            "estimated_completion_time": int(minutes),
            "maximum_allowed_time": max(int(minutes), spec.assignment_duration_s // 60),
            "reward": int(spec.reward_cents),
            "device_compatibility": ["desktop"],
        }

    def _published(self, study: dict, found_existing: bool = False) -> Published:
        raw = {k: study.get(k) for k in ("id", "status", "internal_name", "total_available_places", "reward",
                                         "estimated_completion_time", "external_study_url") if k in study}
        codes = [c.get("code") for c in study.get("completion_codes") or [] if isinstance(c, dict)]
        raw["completion_code"] = codes[0] if codes else ""
        return Published(external_id=study["id"], found_existing=found_existing, raw=raw,
                         preview_url=f"https://app.prolific.com/researcher/workspaces/studies/{study['id']}")

    def find_study(self, internal_name: str) -> dict | None:
        """The study we created with this internal name (a retry after a failure or a time-out)."""
        path, params = "/studies/", {"page_size": PAGE_SIZE}
        seen = 0
        while path and seen < 50:
            page = self._client().call("GET", path, "look the study up", params=params, repeatable=True)
            for study in page.get("results", []):
                if study.get("internal_name") == internal_name:
                    return study
            path, params, seen = _next_path(page, self._client().base_url), None, seen + 1
        return None

    def publish(self, spec: PublishSpec) -> Published:
        body = self.study_body(spec)  # refuses a non-https start page before any call
        client = self._client()
        study = self.find_study(spec.annotation) if spec.look_up_first else None
        found = study is not None
        if study is None:
            study = client.call("POST", "/studies/", "create the study", body=body)
        if study.get("status", "UNPUBLISHED") == "UNPUBLISHED":
            client.call("POST", f"/studies/{study['id']}/transition/", "publish the study",
                        body={"action": "PUBLISH"})
            study = client.call("GET", f"/studies/{study['id']}/", "read the study back", repeatable=True)
        return self._published(study, found_existing=found)

    def expire(self, external_id: str) -> None:
        self._client().call("POST", f"/studies/{external_id}/transition/", "stop the study",
                            body={"action": "STOP"}, repeatable=True)

    # --- submissions --------------------------------------------------------------------------------
    def assignments(self, external_id: str) -> list[RemoteAssignment]:
        """Submissions that are done (awaiting review, approved, rejected); active and returned ones wait."""
        out, path, params = [], "/submissions/", {"study": external_id, "page_size": PAGE_SIZE}
        while path:
            page = self._client().call("GET", path, "read the study's submissions", params=params, repeatable=True)
            for sub in page.get("results", []):
                word = STATUS_WORDS.get(sub.get("status", ""))
                if word is None:
                    continue
                out.append(RemoteAssignment(external_id=sub["id"],
                                            worker_id=sub.get("participant_id") or sub.get("participant") or "",
                                            status=word, accepted_at=_parse_time(sub.get("started_at")),
                                            submitted_at=_parse_time(sub.get("completed_at")), raw=sub))
            path, params = _next_path(page, self._client().base_url), None
        return out

    def submission(self, submission_id: str) -> dict:
        return self._client().call("GET", f"/submissions/{submission_id}/", "read the submission", repeatable=True)

    def _transition(self, submission_id: str, body: dict, wanted: str, what: str) -> None:
        try:
            self._client().call("POST", f"/submissions/{submission_id}/transition/", what, body=body,
                                repeatable=True)
        except CrowdRequestError as exc:
            if exc.code != "http-400":
                raise
            try:
                status = self.submission(submission_id).get("status", "")
            except CrowdError:
                raise exc from None
            if status != wanted:
                raise
            log.info("Prolific submission %s was already %s", submission_id, wanted)

    def approve(self, assignment_id: str, feedback: str = "") -> None:
        self._transition(assignment_id, {"action": "APPROVE"}, "APPROVED", "approve the submission")

    def check_rejection(self, feedback: str, category: str) -> None:
        from workers.models import RejectionCategory

        if category not in RejectionCategory.values:
            raise CrowdRequestError(f"Prolific needs a rejection category (one of {', '.join(RejectionCategory.values)}"
                                    f"), not {category!r}")
        n = len((feedback or "").strip())
        if n < MIN_REJECTION_MESSAGE:
            raise CrowdRequestError(f"Prolific needs a rejection message of at least {MIN_REJECTION_MESSAGE} "
                                    f"characters that tells the participant what was wrong; this one has {n}")

    def reject(self, assignment_id: str, feedback: str, category: str = "") -> None:
        self.check_rejection(feedback, category)
        self._transition(assignment_id, {"action": "REJECT", "message": feedback.strip(),
                                         "rejection_category": category}, "REJECTED", "reject the submission")

    # --- bonuses: two steps, the second never repeated ------------------------------------------------
    def bonus_set_up(self, study_id: str, submission_id: str, amount_cents: int) -> dict:
        """Prolific's bulk bonus record (pays nothing): ``{"id": ..., "total_amount": cents with fees, ...}``."""
        return self._client().call("POST", "/submissions/bonus-payments/", "set the bonus up",
                                   body={"study_id": study_id,
                                         "csv_bonuses": f"{submission_id},{cents_to_dollars(amount_cents)}\n"})

    def bonus_pay(self, bonus_id: str) -> None:
        """Pays: NOT idempotent. Called once per recorded bonus (``Payment.pay_sent_at``)."""
        self._client().call("POST", f"/bulk-bonus-payments/{bonus_id}/pay/", "pay the bonus", body={})

    def bonus_paid(self, submission_id: str, amount_cents: int) -> bool:
        """Whether the submission shows a paid bonus of this amount (Prolific pays within minutes)."""
        paid = self.submission(submission_id).get("bonus_payments") or []
        return any(int(round(float(v))) == int(amount_cents) for v in paid)

    def bonus(self, worker_id: str, assignment_id: str, amount_cents: int, reason: str, token: str) -> None:
        raise CrowdError("Prolific bonuses go through workers.actions.decisions.send_bonus (set up, then paid once)")


def _next_path(page: dict, base_url: str) -> str | None:
    """The next page of a list answer (``_links.next.href``), as a path under the API root."""
    href = ((page.get("_links") or {}).get("next") or {}).get("href") or page.get("next")
    if not href:
        return None
    if href.startswith(base_url):
        return href[len(base_url):]
    marker = "/api/v1"
    return href.split(marker, 1)[1] if marker in href else None
