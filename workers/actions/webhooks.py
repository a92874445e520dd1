"""Prolific's webhooks: check the signature, find the publication the event is about (the view syncs it).

Prolific signs each hook: ``X-Prolific-Request-Signature`` is the base64 of HMAC-SHA256 over the
``X-Prolific-Request-Timestamp`` followed by the body, keyed with the subscription's secret
(``PROLIFIC_WEBHOOK_SECRET``). An event only says *which* study or submission changed; the sync reads the
state back from the API, keyed by publication and idempotent, so a second delivery changes nothing.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import time

from workers import conf
from workers.errors import Refused
from workers.models import CrowdAssignment, Publication


def signature(secret: str, timestamp: str, body: bytes) -> str:
    digest = hmac.new(secret.encode(), timestamp.encode() + body, hashlib.sha256).digest()
    return base64.b64encode(digest).decode()


def verify(body: bytes, sig: str, timestamp: str, now: float | None = None) -> None:
    secret = conf.prolific_webhook_secret()
    if not secret:
        raise Refused("Prolific webhooks are not configured here (no PROLIFIC_WEBHOOK_SECRET)", code="signature")
    if not sig or not timestamp:
        raise Refused("no X-Prolific-Request-Signature / X-Prolific-Request-Timestamp header", code="signature")
    try:
        age = abs((time.time() if now is None else now) - float(timestamp))
    except ValueError:
        raise Refused("the webhook timestamp is not a UNIX time", code="signature") from None
    if age > conf.prolific_webhook_max_age_s():
        raise Refused(f"the webhook is {age:.0f} s old: refused (replayed or a clock far off)", code="signature")
    candidates = [body]
    try:  # Prolific's own example signs json.dumps of the parsed body: accept that spelling too
        candidates.append(json.dumps(json.loads(body)).encode())
    except ValueError:
        pass
    if not any(hmac.compare_digest(signature(secret, timestamp, c), sig.strip()) for c in candidates):
        raise Refused("the webhook signature does not match", code="signature")


def publication_of(payload: dict) -> Publication | None:
    """The Prolific publication an event is about: by its study id, else by the submission it names."""
    study = payload.get("study_id") or (payload.get("resource_id") if "study" in str(payload.get("event_type"))
                                        else None)
    if study:
        pub = Publication.objects.filter(backend="prolific", external_id=str(study)).first()
        if pub is not None:
            return pub
    resource = payload.get("resource_id") or payload.get("submission_id")
    if resource:
        crowd = CrowdAssignment.objects.select_related("publication").filter(
            publication__backend="prolific", external_id=str(resource)).first()
        if crowd is not None:
            return crowd.publication
    return None


def read_prolific_hook(body: bytes, sig: str, timestamp: str) -> tuple[dict, Publication | None]:
    """The verified event and the publication it is about (None: not ours); the caller queues its sync."""
    verify(body, sig, timestamp)
    try:
        payload = json.loads(body or b"{}")
    except ValueError:
        raise Refused("the webhook body is not JSON") from None
    if not isinstance(payload, dict):
        raise Refused("the webhook body is not a JSON object")
    return payload, publication_of(payload)
