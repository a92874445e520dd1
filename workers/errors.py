"""Errors of the crowd side: what went wrong with a backend call, said plainly, never swallowed."""

from __future__ import annotations


class CrowdError(Exception):
    """Base of every crowd failure. ``retryable`` says whether trying again later may succeed."""

    retryable = False

    def __init__(self, message: str, code: str = ""):
        super().__init__(message)
        self.message = message
        self.code = code


class CrowdConfigError(CrowdError):
    """The platform is not set up for this backend (no HTTPS site URL, no credentials...)."""


class CrowdRequestError(CrowdError):
    """The service refused the request (bad parameters, wrong state): retrying will not help."""


class CrowdServiceError(CrowdError):
    """The service failed on its side (ServiceFault) even after bounded retries."""

    retryable = True


class CrowdUnavailable(CrowdError):
    """The service could not be reached at all (network, closed endpoint)."""

    retryable = True


class Refused(CrowdError):
    """A worker may not take (or see) this work: limits, blocked, wrong worker, full task."""
