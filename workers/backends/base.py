"""The CrowdBackend interface: what any marketplace must do for us, in our own terms (cents, seconds).

Backends never touch the database: actions (``workers.actions``) record every call before and after,
so the backend can stay a thin, testable translation of one marketplace's API.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from datetime import datetime


@dataclass(frozen=True)
class PublishSpec:
    """One task as offered to the crowd."""

    title: str
    description: str
    keywords: str
    reward_cents: int
    max_assignments: int
    assignment_duration_s: int
    lifetime_s: int
    auto_approval_delay_s: int
    start_url: str  # our page the worker opens (MTurk: the ExternalQuestion URL)
    request_token: str  # the same for every retry of this publication
    annotation: str  # our own reference, stored with the HIT (RequesterAnnotation), to find it again
    qualification_requirements: list = field(default_factory=list)
    look_up_first: bool = False  # a retry of an earlier attempt: find an existing HIT before creating
    estimated_minutes: int = 0  # Prolific's estimated completion time; 0: made from the time allowed


@dataclass(frozen=True)
class Published:
    external_id: str
    expires_at: datetime | None = None
    preview_url: str = ""
    found_existing: bool = False
    raw: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RemoteAssignment:
    external_id: str
    worker_id: str
    status: str  # "Submitted", "Approved", "Rejected" (MTurk's words)
    accepted_at: datetime | None = None
    submitted_at: datetime | None = None
    raw: dict = field(default_factory=dict)


class CrowdBackend(ABC):
    name: str = ""
    sandbox: bool = False

    @abstractmethod
    def publish(self, spec: PublishSpec) -> Published:
        """Offer the task; a retry with the same ``request_token`` returns the same HIT."""

    @abstractmethod
    def assignments(self, external_id: str) -> list[RemoteAssignment]:
        """Every assignment of the HIT with its state at the backend (all pages)."""

    @abstractmethod
    def approve(self, assignment_id: str, feedback: str = "") -> None:
        """Approve and pay the reward; approving an already approved assignment is not an error."""

    @abstractmethod
    def reject(self, assignment_id: str, feedback: str, category: str = "") -> None:
        """Reject with feedback the worker sees (required); ``category``: Prolific's rejection category."""

    def check_rejection(self, feedback: str, category: str) -> None:
        """Raise ``CrowdRequestError`` before anything is recorded when the backend would refuse this rejection."""
        return None

    @abstractmethod
    def bonus(self, worker_id: str, assignment_id: str, amount_cents: int, reason: str, token: str) -> None:
        """Pay a bonus once per ``token``."""

    @abstractmethod
    def expire(self, external_id: str) -> None:
        """Stop offering the HIT."""

    def fee_cents(self, reward_cents: int, max_assignments: int) -> int:
        """The backend's fee per assignment (estimate for the dry run)."""
        return 0


def cents_to_dollars(cents: int) -> str:
    """MTurk's money strings: 50 -> "0.50"."""
    cents = int(cents)
    if cents < 0:
        raise ValueError("amounts are never negative")
    return f"{cents // 100}.{cents % 100:02d}"
