"""Crowd settings: read from Django settings first, then the environment, then a safe default.

The lead adds these to settings.py and README's configuration table; reading them here with defaults
keeps the app usable before that.
"""

from __future__ import annotations

import os

from django.conf import settings

MTURK_LIVE_ENDPOINT = "https://mturk-requester.us-east-1.amazonaws.com"
MTURK_SANDBOX_ENDPOINT = "https://mturk-requester-sandbox.us-east-1.amazonaws.com"
MTURK_WORKER_ORIGINS = ("https://www.mturk.com", "https://worker.mturk.com", "https://workersandbox.mturk.com")
MTURK_SUBMIT_ORIGINS = ("https://www.mturk.com", "https://workersandbox.mturk.com")

_TRUE = {"1", "true", "yes", "on"}


def setting(name: str, default=None):
    """settings.NAME, else $NAME, else ``default`` (strings from the environment stay strings)."""
    value = getattr(settings, name, None)
    if value is None:
        value = os.environ.get(name)
    return default if value is None else value


def setting_bool(name: str, default: bool) -> bool:
    value = setting(name, None)
    if value is None:
        return default
    if isinstance(value, bool):
        return value
    return str(value).strip().lower() in _TRUE


def setting_list(name: str, default) -> list[str]:
    value = setting(name, None)
    if value is None:
        return list(default)
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return list(value)


def site_url() -> str:
    """The public base URL (SANE_SITE_URL) that start links and ExternalQuestion URLs are built on."""
    url = getattr(settings, "SITE_URL", None) or os.environ.get("SANE_SITE_URL") or "http://127.0.0.1:8000"
    return str(url).rstrip("/")


def mturk_sandbox() -> bool:
    return setting_bool("MTURK_SANDBOX", True)


def mturk_endpoint(sandbox: bool) -> str:
    configured = setting("MTURK_ENDPOINT_URL", "")
    if configured:
        return str(configured)
    return MTURK_SANDBOX_ENDPOINT if sandbox else MTURK_LIVE_ENDPOINT


def mturk_worker_origins() -> list[str]:
    return setting_list("MTURK_WORKER_ORIGINS", MTURK_WORKER_ORIGINS)


def mturk_submit_origins() -> list[str]:
    return setting_list("MTURK_SUBMIT_ORIGINS", MTURK_SUBMIT_ORIGINS)


def mturk_retries() -> int:
    return int(setting("MTURK_SERVICE_FAULT_RETRIES", 3))


def mturk_backoff_s() -> float:
    return float(setting("MTURK_RETRY_BACKOFF_S", 1.0))


def builtin_fee_rate() -> float:
    return float(setting("CROWD_BUILTIN_FEE_RATE", 0.0))


# --- Prolific (https://docs.prolific.com/api-reference) -------------------------------------------------
PROLIFIC_API_URL = "https://api.prolific.com/api/v1"
PROLIFIC_COMPLETION_URL = "https://app.prolific.com/submissions/complete?cc={code}"


def prolific_token() -> str:
    """PROLIFIC_TOKEN from the environment (or settings): never stored in the database, never printed."""
    return str(setting("PROLIFIC_TOKEN", "") or "")


def prolific_api_url() -> str:
    """PROLIFIC_API_URL: Prolific's API root; a test or a recording stands in by changing it."""
    return str(setting("PROLIFIC_API_URL", PROLIFIC_API_URL)).rstrip("/")


def prolific_completion_url() -> str:
    """Where a finished participant is sent, ``{code}`` replaced by the study's completion code."""
    return str(setting("PROLIFIC_COMPLETION_URL", PROLIFIC_COMPLETION_URL))


def prolific_timeout_s() -> float:
    return float(setting("PROLIFIC_TIMEOUT_S", 20.0))


def prolific_retries() -> int:
    """How many times a 429 or (for calls safe to repeat) a 5xx is tried again before the error is shown."""
    return int(setting("PROLIFIC_RETRIES", 2))


def prolific_max_wait_s() -> float:
    """The longest Retry-After the back end waits for by itself; a longer one is shown to the manager."""
    return float(setting("PROLIFIC_MAX_RETRY_WAIT_S", 10.0))


def prolific_webhook_secret() -> str:
    """PROLIFIC_WEBHOOK_SECRET: the hook subscription's secret; empty: the webhook endpoint refuses everything."""
    return str(setting("PROLIFIC_WEBHOOK_SECRET", "") or "")


def prolific_webhook_max_age_s() -> int:
    return int(setting("PROLIFIC_WEBHOOK_MAX_AGE_S", 300))
