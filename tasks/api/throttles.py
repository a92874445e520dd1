"""Rate limits of the tool's costly endpoints (one-click and the engine's fits, tracking, sync).

One counter per scope and per *caller*: a capability link counts as its assignment's token (each
link its own budget, whatever address it comes from), a logged-in user as that user. The rates are
``SANE_API_RATES`` in the settings (``{"oneclick": "120/min", ...}``; an empty or missing rate turns
that scope's limit off) and are read on each request, so ``override_settings`` changes them in tests.
The counters live in Django's default cache (Redis when ``REDIS_URL`` is set, shared by every
gunicorn worker; local memory otherwise). A refused request is answered 429 with ``detail`` and a
``Retry-After`` header (DRF's ``Throttled``).
"""

from __future__ import annotations

import math

from django.conf import settings
from rest_framework.throttling import SimpleRateThrottle

from tasks.api.permissions import Capability


def caller_key(request) -> str | None:
    """Who is calling: ``link:<token>`` for a capability, ``user:<id>`` for a login, None otherwise."""
    if isinstance(request.auth, Capability):
        return f"link:{request.auth.assignment.token}"
    user = getattr(request, "user", None)
    if user is not None and user.is_authenticated:
        # the join time too: a database that hands out an id again (SQLite after a rollback) gives a
        # new user a fresh budget
        joined = user.date_joined.timestamp() if getattr(user, "date_joined", None) else 0
        return f"user:{user.pk}:{joined:.6f}"
    return None


class CallerRateThrottle(SimpleRateThrottle):
    """DRF's scoped throttle keyed by the capability link or the user; a subclass names the scope."""

    cache_format = "sane_throttle:%(scope)s:%(ident)s"

    def __init__(self):  # the rate is read from the settings on each request (allow_request)
        self.rate = None
        self.num_requests = self.duration = None

    def get_rate(self):
        return (getattr(settings, "SANE_API_RATES", None) or {}).get(self.scope) or None

    def allow_request(self, request, view):
        self.rate = self.get_rate()
        self.num_requests, self.duration = self.parse_rate(self.rate)
        return super().allow_request(request, view)

    def get_cache_key(self, request, view):
        ident = caller_key(request)
        if ident is None:
            return None
        return self.cache_format % {"scope": self.scope, "ident": ident}

    def wait(self):
        """Seconds until the oldest request of the window leaves it (at least 1)."""
        if not self.history:
            return float(self.duration)
        return float(max(1, math.ceil(self.duration - (self.now - self.history[-1]))))


class OneClickThrottle(CallerRateThrottle):
    """One-click and the engine's fits (re-fit, height), one budget: the ``oneclick`` rate."""

    scope = "oneclick"


class TrackThrottle(CallerRateThrottle):
    """Tracking to the next frame: the ``track`` rate."""

    scope = "track"


class CarryThrottle(CallerRateThrottle):
    """The long requests (carry to the end, interpolation, a track's size), one budget: the
    ``carry`` rate. Where the settings name no ``carry`` rate, ``DEFAULT_CARRY_RATE`` holds (each of
    these requests may take seconds); an empty ``carry`` rate turns the limit off."""

    scope = "carry"

    def get_rate(self):
        rates = getattr(settings, "SANE_API_RATES", None) or {}
        return (rates["carry"] or None) if "carry" in rates else DEFAULT_CARRY_RATE


DEFAULT_CARRY_RATE = "20/min"


class SyncThrottle(CallerRateThrottle):
    """The tool's write batches: the ``sync`` rate."""

    scope = "sync"
