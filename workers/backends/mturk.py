"""Amazon Mechanical Turk through boto3's ``mturk`` client (API 2017-01-17).

MTurk closed for good on 2026-09-30; this backend still speaks the real API against a configurable
endpoint (``MTURK_ENDPOINT_URL``) so a compatible service, the sandbox or a recording can stand in.

Error policy: ``ServiceFault`` (the service failed) is retried a bounded number of times with back-off,
then raised as ``CrowdServiceError``; ``RequestError`` (the service refused) is raised at once as
``CrowdRequestError`` with the service's message; an unreachable endpoint raises ``CrowdUnavailable``.
Nothing is swallowed: the only errors turned into success are the service saying the very thing we
asked for already happened (a HIT that exists for our UniqueRequestToken, an assignment already
approved, a bonus token already processed), and each of those is confirmed by looking it up.
"""

from __future__ import annotations

import logging
import re
import time
from datetime import UTC, date, datetime
from xml.sax.saxutils import escape

from workers import conf
from workers.backends.base import CrowdBackend, Published, PublishSpec, RemoteAssignment, cents_to_dollars
from workers.errors import CrowdConfigError, CrowdError, CrowdRequestError, CrowdServiceError, CrowdUnavailable

log = logging.getLogger(__name__)

EXTERNAL_QUESTION_NS = ("http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2006-07-14/"
                        "ExternalQuestion.xsd")
ASSIGNMENT_STATUSES = ["Submitted", "Approved", "Rejected"]
PAGE_SIZE = 100
_HIT_ID = re.compile(r"\b[A-Z0-9]{30}\b")
_DUPLICATE = re.compile(r"already (been )?(processed|exists)|idempotency token|HitAlreadyExists", re.I)
_TRANSIENT_CODES = {"ServiceFault", "ServiceUnavailable", "InternalFailure", "Throttling", "ThrottlingException"}


def external_question(url: str, frame_height: int = 0) -> str:
    """The ExternalQuestion XML: MTurk frames our HTTPS page; FrameHeight 0 gives it the whole window."""
    if not url.lower().startswith("https://"):
        raise CrowdConfigError(f"MTurk only frames HTTPS pages; the start page is {url!r} "
                               "(set SANE_SITE_URL to the public https:// address)")
    return (f'<ExternalQuestion xmlns="{EXTERNAL_QUESTION_NS}">'
            f"<ExternalURL>{escape(url)}</ExternalURL>"
            f"<FrameHeight>{int(frame_height)}</FrameHeight>"
            "</ExternalQuestion>")


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items() if k != "ResponseMetadata"}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (datetime, date)):
        return value.isoformat()
    return value


def make_client(sandbox: bool | None = None):
    """A boto3 ``mturk`` client from the settings (endpoint, region, credentials); no call is made."""
    import boto3  # boto3 and botocore load only when an MTurk client is made
    from botocore.config import Config

    sandbox = conf.mturk_sandbox() if sandbox is None else sandbox
    kwargs = {"region_name": str(conf.setting("MTURK_REGION", "us-east-1")),
              "endpoint_url": conf.mturk_endpoint(sandbox),
              # one attempt per call at the botocore level: the bounded retries are ours (below)
              "config": Config(connect_timeout=5, read_timeout=30, retries={"total_max_attempts": 1})}
    key = conf.setting("MTURK_AWS_ACCESS_KEY_ID", "") or conf.setting("AWS_ACCESS_KEY_ID", "")
    secret = conf.setting("MTURK_AWS_SECRET_ACCESS_KEY", "") or conf.setting("AWS_SECRET_ACCESS_KEY", "")
    if key and secret:
        kwargs.update(aws_access_key_id=str(key), aws_secret_access_key=str(secret))
    return boto3.client("mturk", **kwargs)


class MTurkBackend(CrowdBackend):
    name = "mturk"

    def __init__(self, client, sandbox: bool | None = None, retries: int | None = None,
                 backoff_s: float | None = None, sleep=time.sleep):
        self.client = client
        endpoint = getattr(getattr(client, "meta", None), "endpoint_url", "") or ""
        self.sandbox = ("sandbox" in endpoint) if sandbox is None else bool(sandbox)
        self.retries = conf.mturk_retries() if retries is None else int(retries)
        self.backoff_s = conf.mturk_backoff_s() if backoff_s is None else float(backoff_s)
        self.sleep = sleep

    # --- the one place that talks to the service -------------------------------------------------
    def _call(self, method: str, **params) -> dict:
        from botocore.exceptions import (  # botocore loads only once MTurk is called
            BotoCoreError,
            ClientError,
            ConnectionClosedError,
            ConnectTimeoutError,
            EndpointConnectionError,
            NoCredentialsError,
            ReadTimeoutError,
        )

        op = "".join(part.capitalize() for part in method.split("_")).replace("Hit", "HIT")
        for attempt in range(self.retries + 1):
            try:
                return getattr(self.client, method)(**params)
            except ClientError as exc:
                err = exc.response.get("Error", {})
                code = err.get("Code", "")
                message = err.get("Message", "") or str(exc)
                turk_code = exc.response.get("TurkErrorCode") or err.get("TurkErrorCode") or ""
                if code in _TRANSIENT_CODES:
                    if attempt < self.retries:
                        log.warning("MTurk %s: %s (%s), retry %d of %d", op, code, message, attempt + 1, self.retries)
                        self.sleep(self.backoff_s * (2 ** attempt))
                        continue
                    raise CrowdServiceError(f"MTurk {op} failed {attempt + 1} times ({code}): {message}",
                                            code=turk_code or code) from exc
                raise CrowdRequestError(f"MTurk refused {op} ({code}{', ' + turk_code if turk_code else ''}): "
                                        f"{message}", code=turk_code or code) from exc
            except NoCredentialsError as exc:
                raise CrowdConfigError("no AWS credentials for MTurk (set AWS_ACCESS_KEY_ID and "
                                       "AWS_SECRET_ACCESS_KEY)") from exc
            except (EndpointConnectionError, ConnectTimeoutError, ReadTimeoutError, ConnectionClosedError) as exc:
                raise CrowdUnavailable(f"MTurk endpoint {self.client.meta.endpoint_url} unreachable during {op}: "
                                       f"{exc} (MTurk closed on 2026-09-30: use the built-in backend or set "
                                       "MTURK_ENDPOINT_URL)") from exc
            except BotoCoreError as exc:
                raise CrowdRequestError(f"MTurk {op} could not be sent: {exc}") from exc
        raise AssertionError("unreachable")  # the loop always returns or raises

    # --- publishing -------------------------------------------------------------------------------
    def preview_url(self, group_id: str) -> str:
        host = "https://workersandbox.mturk.com" if self.sandbox else "https://worker.mturk.com"
        return f"{host}/mturk/preview?groupId={group_id}" if group_id else ""

    def _published(self, hit: dict, found_existing: bool = False) -> Published:
        return Published(external_id=hit["HITId"], expires_at=hit.get("Expiration"),
                         preview_url=self.preview_url(hit.get("HITGroupId", "")), found_existing=found_existing,
                         raw=_jsonable(hit))

    def create_hit_params(self, spec: PublishSpec) -> dict:
        params = {
            "MaxAssignments": int(spec.max_assignments),
            "AutoApprovalDelayInSeconds": int(spec.auto_approval_delay_s),
            "LifetimeInSeconds": int(spec.lifetime_s),
            "AssignmentDurationInSeconds": int(spec.assignment_duration_s),
            "Reward": cents_to_dollars(spec.reward_cents),
            "Title": spec.title,
            "Description": spec.description,
            "Question": external_question(spec.start_url),
            "RequesterAnnotation": spec.annotation,
            "UniqueRequestToken": spec.request_token,
        }
        if spec.keywords:
            params["Keywords"] = spec.keywords
        if spec.qualification_requirements:
            params["QualificationRequirements"] = list(spec.qualification_requirements)
        return params

    def publish(self, spec: PublishSpec) -> Published:
        params = self.create_hit_params(spec)  # raises on a non-HTTPS start page before any call
        if spec.look_up_first:  # the token protects only 24 h: an old pending attempt is looked for first
            found = self.find_hit(spec.annotation)
            if found is not None:
                return found
        try:
            return self._published(self._call("create_hit", **params)["HIT"])
        except CrowdRequestError as exc:
            if not _DUPLICATE.search(f"{exc.code} {exc.message}"):
                raise
            log.info("MTurk CreateHIT: token %s was already used; looking the HIT up", spec.request_token)
            match = _HIT_ID.search(exc.message)
            if match:
                return self._published(self._call("get_hit", HITId=match.group(0))["HIT"], found_existing=True)
            found = self.find_hit(spec.annotation)
            if found is None:
                raise CrowdRequestError(f"MTurk says a HIT exists for token {spec.request_token} but no HIT "
                                        f"carries {spec.annotation!r}: {exc.message}", code=exc.code) from exc
            return found

    def find_hit(self, annotation: str) -> Published | None:
        """The HIT we created with this RequesterAnnotation, over every page of ListHITs."""
        token = None
        while True:
            params = {"MaxResults": PAGE_SIZE, **({"NextToken": token} if token else {})}
            page = self._call("list_hits", **params)
            for hit in page.get("HITs", []):
                if hit.get("RequesterAnnotation") == annotation:
                    return self._published(hit, found_existing=True)
            token = page.get("NextToken")
            if not token:
                return None

    # --- assignments ------------------------------------------------------------------------------
    def assignments(self, external_id: str) -> list[RemoteAssignment]:
        out, token = [], None
        while True:
            params = {"HITId": external_id, "MaxResults": PAGE_SIZE, "AssignmentStatuses": list(ASSIGNMENT_STATUSES)}
            if token:
                params["NextToken"] = token
            page = self._call("list_assignments_for_hit", **params)
            for a in page.get("Assignments", []):
                out.append(RemoteAssignment(external_id=a["AssignmentId"], worker_id=a.get("WorkerId", ""),
                                            status=a.get("AssignmentStatus", ""), accepted_at=a.get("AcceptTime"),
                                            submitted_at=a.get("SubmitTime"), raw=_jsonable(a)))
            token = page.get("NextToken")
            if not token:
                return out

    def assignment_status(self, assignment_id: str) -> str:
        return self._call("get_assignment", AssignmentId=assignment_id)["Assignment"].get("AssignmentStatus", "")

    def _already(self, assignment_id: str, wanted: str, exc: CrowdError) -> None:
        """After a refusal: fine if the assignment is already in the wanted state, else the refusal stands."""
        try:
            status = self.assignment_status(assignment_id)
        except CrowdError:
            raise exc from None
        if status != wanted:
            raise exc
        log.info("MTurk assignment %s was already %s", assignment_id, wanted)

    def approve(self, assignment_id: str, feedback: str = "") -> None:
        params = {"AssignmentId": assignment_id, **({"RequesterFeedback": feedback[:1024]} if feedback else {})}
        try:
            self._call("approve_assignment", **params)
        except CrowdRequestError as exc:
            self._already(assignment_id, "Approved", exc)

    def reject(self, assignment_id: str, feedback: str, category: str = "") -> None:
        if not (feedback or "").strip():
            raise CrowdRequestError("MTurk requires feedback to reject an assignment: say what was wrong")
        try:
            self._call("reject_assignment", AssignmentId=assignment_id, RequesterFeedback=feedback[:1024])
        except CrowdRequestError as exc:
            self._already(assignment_id, "Rejected", exc)

    def bonus(self, worker_id: str, assignment_id: str, amount_cents: int, reason: str, token: str) -> None:
        if amount_cents <= 0:
            raise CrowdRequestError("a bonus must be positive")
        if not (reason or "").strip():
            raise CrowdRequestError("MTurk requires a reason for a bonus")
        try:
            self._call("send_bonus", WorkerId=worker_id, BonusAmount=cents_to_dollars(amount_cents),
                       AssignmentId=assignment_id, Reason=reason, UniqueRequestToken=token)
        except CrowdRequestError as exc:
            if not _DUPLICATE.search(f"{exc.code} {exc.message}"):
                raise
            log.info("MTurk SendBonus: token %s was already processed (paid before)", token)

    def expire(self, external_id: str) -> None:
        # a time in the past expires the HIT now
        self._call("update_expiration_for_hit", HITId=external_id, ExpireAt=datetime(2015, 1, 1, tzinfo=UTC))

    def fee_cents(self, reward_cents: int, max_assignments: int) -> int:
        """MTurk's commission: 20 %, 40 % for HITs with 10 or more assignments, at least 1 cent."""
        rate = 0.4 if max_assignments >= 10 else 0.2
        return max(1, int(round(reward_cents * rate)))
