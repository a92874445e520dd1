"""The built-in backend: our own start links, usable with any marketplace (completion codes) or invitees.

There is no external service: a HIT is the publication's start link, assignments live in our database,
and approvals and bonuses are entries of the payment ledger, settled by whoever runs the study.
"""

from __future__ import annotations

from datetime import timedelta

from django.utils import timezone

from workers import conf
from workers.backends.base import CrowdBackend, Published, PublishSpec, RemoteAssignment
from workers.models import CrowdAssignment


class BuiltinBackend(CrowdBackend):
    name = "builtin"

    def publish(self, spec: PublishSpec) -> Published:
        return Published(external_id=spec.request_token, preview_url=spec.start_url,
                         expires_at=timezone.now() + timedelta(seconds=spec.lifetime_s))

    def assignments(self, external_id: str) -> list[RemoteAssignment]:
        rows = CrowdAssignment.objects.filter(publication__backend=self.name, publication__external_id=external_id) \
            .select_related("assignment__annotator__worker")
        status = {"approved": "Approved", "rejected": "Rejected"}
        return [RemoteAssignment(external_id=ca.external_id, worker_id=ca.assignment.annotator.worker.external_id,
                                 status=status.get(ca.assignment.status, "Submitted" if ca.submitted_at else ""),
                                 accepted_at=ca.created_at, submitted_at=ca.submitted_at)
                for ca in rows if ca.assignment.annotator_id and hasattr(ca.assignment.annotator, "worker")]

    def approve(self, assignment_id: str, feedback: str = "") -> None:
        return None  # the ledger entry is the approval

    def reject(self, assignment_id: str, feedback: str, category: str = "") -> None:
        return None

    def bonus(self, worker_id: str, assignment_id: str, amount_cents: int, reason: str, token: str) -> None:
        return None

    def expire(self, external_id: str) -> None:
        return None  # the publication's status closes the start link

    def fee_cents(self, reward_cents: int, max_assignments: int) -> int:
        return int(round(reward_cents * conf.builtin_fee_rate()))
