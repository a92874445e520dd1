"""The crowd: workers, per-project crowd policy, qualifications, published HITs, crowd assignments, payments.

Write logic lives in ``workers.actions``. Money moves only through ``Payment`` rows whose ``key`` is the
idempotency key (and MTurk's UniqueRequestToken for bonuses): a retried call finds the row and never pays
twice.
"""

from __future__ import annotations

import secrets

from django.db import models
from django.db.models import Avg, Count, Q, Sum
from django.db.models.functions import Coalesce

from tasks.actions.annotators import ensure_annotator


class TrustChange(models.Model):
    """The crowd's trust policy moved an annotator's trust once for this assignment (the key)."""

    assignment = models.OneToOneField("tasks.Assignment", on_delete=models.CASCADE, related_name="trust_change")
    report = models.ForeignKey("tasks.QAReport", on_delete=models.SET_NULL, null=True, related_name="trust_changes")
    before = models.FloatField()
    after = models.FloatField()
    at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["at", "pk"]


class Backend(models.TextChoices):
    BUILTIN = "builtin", "built-in links"
    MTURK = "mturk", "Amazon Mechanical Turk"
    PROLIFIC = "prolific", "Prolific"


class RejectionCategory(models.TextChoices):
    """Prolific's rejection categories (its transition call needs one to reject)."""

    TOO_QUICKLY = "TOO_QUICKLY", "too quickly"
    TOO_SLOWLY = "TOO_SLOWLY", "too slowly"
    FAILED_INSTRUCTIONS = "FAILED_INSTRUCTIONS", "did not follow the instructions"
    INCOMP_LONGITUDINAL = "INCOMP_LONGITUDINAL", "incomplete longitudinal study"
    FAILED_CHECK = "FAILED_CHECK", "failed an attention check"
    LOW_EFFORT = "LOW_EFFORT", "low effort"
    MALINGERING = "MALINGERING", "malingering"
    NO_CODE = "NO_CODE", "no completion code"
    BAD_CODE = "BAD_CODE", "wrong completion code"
    NO_DATA = "NO_DATA", "no data"
    UNSUPP_DEVICE = "UNSUPP_DEVICE", "unsupported device"
    OTHER = "OTHER", "other"


class WorkerQuerySet(models.QuerySet):
    def with_stats(self):
        """Statistics computed from the rows themselves (never a stale copy)."""
        a = "annotator__assignments"
        return self.annotate(
            n_assignments=Count(a, distinct=True),
            n_submitted=Count(a, filter=Q(**{f"{a}__status__in": ["submitted", "approved", "rejected"]}),
                              distinct=True),
            n_approved=Count(a, filter=Q(**{f"{a}__status": "approved"}), distinct=True),
            n_rejected=Count(a, filter=Q(**{f"{a}__status": "rejected"}), distinct=True),
            mean_agreement=Avg(f"{a}__agreement_iou"),
            mean_gold_iou=Avg(f"{a}__gold_iou"),
            mean_gold_recall=Avg(f"{a}__gold_recall"),
        )


class Worker(models.Model):
    backend = models.CharField(max_length=40, default="builtin", help_text="crowd backend that knows this worker")
    external_id = models.CharField(max_length=200, help_text="the worker's id at that backend")
    display_name = models.CharField(max_length=200, blank=True)
    annotator = models.OneToOneField("tasks.Annotator", on_delete=models.PROTECT, related_name="worker",
                                     help_text="the work's identity of this worker (trust, blocked, assignments)")
    created_at = models.DateTimeField(auto_now_add=True)
    last_seen_at = models.DateTimeField(null=True, blank=True)

    objects = WorkerQuerySet.as_manager()

    class Meta:
        ordering = ["backend", "external_id"]
        constraints = [models.UniqueConstraint(fields=["backend", "external_id"], name="worker_once_per_backend")]

    def __str__(self) -> str:
        return self.display_name or f"{self.backend}:{self.external_id}"

    def save(self, *args, **kwargs):
        """A worker always has its identity in the work, named as the worker is named here."""
        self.annotator = ensure_annotator(self.annotator if self.annotator_id else None, label=str(self))
        super().save(*args, **kwargs)

    @property
    def trust_score(self) -> float:
        return self.annotator.trust

    @property
    def blocked(self) -> bool:
        return self.annotator.blocked

    def paid_cents(self) -> int:
        return int(self.payments.filter(status=Payment.Status.SENT).aggregate(s=Coalesce(Sum("amount_cents"), 0))["s"])


def worker_of(assignment) -> Worker | None:
    """The crowd worker behind an assignment (None for staff assignments)."""
    if not assignment.annotator_id:
        return None
    return Worker.objects.filter(annotator_id=assignment.annotator_id).first()


def default_qualifications() -> list[dict]:
    """MTurk's system qualification: at least 95 % of the worker's past assignments approved."""
    return [{"QualificationTypeId": "000000000000000000L0", "Comparator": "GreaterThanOrEqualTo",
             "IntegerValues": [95]}]


class CrowdPolicy(models.Model):
    """Per-project crowd settings: what a HIT offers, who may take it, and how QA decides pay."""

    project = models.OneToOneField("tasks.Project", on_delete=models.CASCADE, related_name="crowd_policy")
    # the offer
    title = models.CharField(max_length=200, blank=True, help_text="HIT title; empty: made from the project")
    description = models.TextField(blank=True)
    keywords = models.CharField(max_length=500, default="lidar, 3d, bounding boxes, annotation")
    reward_cents = models.PositiveIntegerField(null=True, blank=True, help_text="empty: the project's reward")
    assignment_duration_s = models.PositiveIntegerField(default=3600, help_text="time a worker has once started")
    lifetime_s = models.PositiveIntegerField(default=7 * 86400, help_text="how long the HIT stays on offer")
    auto_approval_delay_s = models.PositiveIntegerField(default=3 * 86400,
                                                        help_text="MTurk approves by itself after this long")
    qualification_requirements = models.JSONField(default=default_qualifications, blank=True,
                                                  help_text="MTurk QualificationRequirements, as the API takes them")
    # who may take it (built-in backend; MTurk enforces one assignment per HIT per worker itself)
    max_assignments_per_worker = models.PositiveIntegerField(default=100, help_text="per worker in this project")
    required_qualification = models.CharField(max_length=100, blank=True,
                                              help_text="name of a qualification a built-in worker must have passed")
    # completion (built-in, Prolific-style)
    completion_code = models.CharField(max_length=100, blank=True,
                                       help_text="one code for the whole study; empty: a code per assignment")
    completion_redirect_url = models.CharField(max_length=500, blank=True,
                                               help_text="where the worker goes with the code, e.g. "
                                                         "https://app.prolific.com/submissions/complete?cc={code}")
    # QA-based approval
    auto_approve = models.BooleanField(default=True)
    auto_reject = models.BooleanField(default=True, help_text="off: failing submissions wait for a person")
    min_agreement_iou = models.FloatField(default=0.5, help_text="mean IoU with the consensus")
    min_gold_iou = models.FloatField(default=0.5, help_text="mean IoU against gold frames")
    min_gold_recall = models.FloatField(default=0.5, help_text="recall@0.5 against gold frames")
    min_trust = models.FloatField(default=0.0, help_text="below this trust score a submission waits for a person")
    qa_timeout_s = models.PositiveIntegerField(default=2 * 86400,
                                               help_text="approve anyway when QA has not scored a submission by then")
    reject_feedback = models.TextField(default="Your boxes did not match the other annotators' and the checked "
                                               "frames closely enough.")
    bonus_cents = models.PositiveIntegerField(default=0, help_text="bonus for high agreement; 0: none")
    bonus_min_agreement_iou = models.FloatField(default=0.8)
    bonus_reason = models.CharField(max_length=500, default="Thank you: your boxes agreed closely with the others'.")
    # Prolific
    prolific_fee_rate = models.FloatField(
        null=True, blank=True,
        help_text="Prolific's service fee as a fraction of rewards and bonuses, as your workspace's plan says "
                  "(e.g. 0.333 for 33.3 %, VAT included where it applies); empty: nothing is published on Prolific")
    estimated_minutes = models.PositiveIntegerField(
        null=True, blank=True, help_text="Prolific's estimated completion time; empty: a third of the time allowed")
    prolific_rejection_category = models.CharField(
        max_length=40, choices=RejectionCategory.choices, default=RejectionCategory.LOW_EFFORT,
        help_text="the category Prolific records with a rejection made by the policy")

    class Meta:
        verbose_name_plural = "crowd policies"

    def __str__(self) -> str:
        return f"crowd policy of {self.project}"

    @classmethod
    def for_project(cls, project) -> CrowdPolicy:
        return cls.objects.get_or_create(project=project)[0]

    def effective_reward_cents(self) -> int:
        return int(self.reward_cents if self.reward_cents is not None else self.project.reward_cents)

    def effective_title(self) -> str:
        return self.title or f"Draw 3D boxes around objects in LiDAR scans ({self.project.name})"

    def effective_description(self) -> str:
        return self.description or ("Click on cars, pedestrians and cyclists in a 3D point cloud to place boxes, "
                                    "check them frame to frame, and submit.")


class QualificationResult(models.Model):
    """A worker's standing on a named test in a project (e.g. 'gold': passed the gold frames)."""

    worker = models.ForeignKey(Worker, on_delete=models.CASCADE, related_name="qualifications")
    project = models.ForeignKey("tasks.Project", on_delete=models.CASCADE, null=True, blank=True,
                                related_name="qualification_results")
    name = models.CharField(max_length=100)
    passed = models.BooleanField(default=False)
    score = models.FloatField(null=True, blank=True)
    source_assignment = models.ForeignKey("tasks.Assignment", on_delete=models.SET_NULL, null=True, blank=True,
                                          related_name="+")
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["worker", "name"]
        constraints = [models.UniqueConstraint(fields=["worker", "project", "name"], name="qualification_once")]


def new_slug() -> str:
    return secrets.token_urlsafe(12)


class Publication(models.Model):
    """A task offered on a backend: an MTurk HIT, or a built-in start link."""

    class Status(models.TextChoices):
        PENDING = "pending", "being published"
        PUBLISHED = "published", "published"
        FAILED = "failed", "failed"
        EXPIRED = "expired", "expired"

    task = models.ForeignKey("tasks.AnnotationTask", on_delete=models.CASCADE, related_name="publications")
    backend = models.CharField(max_length=40, choices=Backend.choices)
    sandbox = models.BooleanField(default=False)
    slug = models.CharField(max_length=40, unique=True, default=new_slug, help_text="public id in start URLs")
    request_token = models.CharField(max_length=64, unique=True, help_text="UniqueRequestToken: a retry is no new HIT")
    external_id = models.CharField(max_length=200, blank=True, help_text="the HIT id at the backend")
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.PENDING)
    reward_cents = models.PositiveIntegerField()
    fee_cents = models.PositiveIntegerField(default=0, help_text="backend fee per assignment (estimate)")
    max_assignments = models.PositiveSmallIntegerField()
    assignment_duration_s = models.PositiveIntegerField()
    lifetime_s = models.PositiveIntegerField()
    start_url = models.URLField(max_length=500, blank=True)
    published_at = models.DateTimeField(null=True, blank=True)
    expires_at = models.DateTimeField(null=True, blank=True)
    last_synced_at = models.DateTimeField(null=True, blank=True)
    attempts = models.PositiveIntegerField(default=0)
    last_error = models.TextField(blank=True)
    response = models.JSONField(default=dict, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        verbose_name = "HIT"
        ordering = ["-created_at"]
        constraints = [models.UniqueConstraint(fields=["task", "backend", "sandbox"], name="publication_once")]

    def __str__(self) -> str:
        where = f"{self.backend}{' sandbox' if self.sandbox else ''}"
        return f"{self.task} on {where} ({self.external_id or self.status})"

    def cost_cents(self) -> int:
        return (self.reward_cents + self.fee_cents) * self.max_assignments


class CrowdAssignment(models.Model):
    """The crowd side of an Assignment: backend ids, where to submit, completion code, the decision."""

    class Decision(models.TextChoices):
        NONE = "", "not decided"
        APPROVED = "approved", "approved"
        REJECTED = "rejected", "rejected"
        HELD = "held", "held for a person"

    class CallState(models.TextChoices):
        NONE = "", "no call"
        PENDING = "pending", "call pending"
        SENT = "sent", "confirmed by the backend"
        FAILED = "failed", "call failed"

    assignment = models.OneToOneField("tasks.Assignment", on_delete=models.CASCADE, related_name="crowd")
    publication = models.ForeignKey(Publication, on_delete=models.PROTECT, related_name="crowd_assignments")
    external_id = models.CharField(max_length=200, help_text="MTurk AssignmentId (built-in: our own id)")
    submit_to = models.URLField(max_length=500, blank=True, help_text="MTurk turkSubmitTo")
    completion_code = models.CharField(max_length=100, blank=True, db_index=True)
    remote_status = models.CharField(max_length=40, blank=True, help_text="what the backend said at the last sync")
    submitted_at = models.DateTimeField(null=True, blank=True)
    decision = models.CharField(max_length=20, choices=Decision.choices, default=Decision.NONE, blank=True)
    decision_reason = models.TextField(blank=True, help_text="why (policy checks or the person's note)")
    feedback = models.TextField(blank=True, help_text="what the worker was told")
    decided_at = models.DateTimeField(null=True, blank=True)
    decided_by = models.CharField(max_length=150, blank=True)
    decision_state = models.CharField(max_length=20, choices=CallState.choices, default=CallState.NONE, blank=True)
    decision_error = models.TextField(blank=True)
    rejection_category = models.CharField(max_length=40, blank=True, choices=RejectionCategory.choices,
                                          help_text="Prolific: the category sent with the rejection")
    synced_at = models.DateTimeField(null=True, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at"]
        constraints = [models.UniqueConstraint(fields=["publication", "external_id"], name="crowd_assignment_once")]

    def __str__(self) -> str:
        return f"{self.publication.backend}:{self.external_id}"


class Payment(models.Model):
    """Every money-moving call: recorded before it is made, confirmed after; ``key`` makes it idempotent."""

    class Kind(models.TextChoices):
        REWARD = "reward", "reward (approval)"
        BONUS = "bonus", "bonus"

    class Status(models.TextChoices):
        PENDING = "pending", "recorded, not yet confirmed"
        SENT = "sent", "confirmed by the backend"
        FAILED = "failed", "failed (will be retried)"

    key = models.CharField(max_length=64, unique=True, help_text="idempotency key (MTurk UniqueRequestToken)")
    kind = models.CharField(max_length=20, choices=Kind.choices)
    worker = models.ForeignKey(Worker, on_delete=models.PROTECT, related_name="payments")
    assignment = models.ForeignKey("tasks.Assignment", on_delete=models.PROTECT, related_name="payments")
    backend = models.CharField(max_length=40, choices=Backend.choices)
    sandbox = models.BooleanField(default=False)
    amount_cents = models.PositiveIntegerField()
    fee_cents = models.PositiveIntegerField(default=0)
    reason = models.TextField(blank=True)
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.PENDING)
    attempts = models.PositiveIntegerField(default=0)
    last_error = models.TextField(blank=True)
    note = models.CharField(max_length=300, blank=True)
    external_id = models.CharField(max_length=200, blank=True,
                                   help_text="the backend's id of this payment (Prolific: the bonus set up)")
    pay_sent_at = models.DateTimeField(null=True, blank=True,
                                       help_text="when the call that pays (not idempotent) was made: never made again")
    created_at = models.DateTimeField(auto_now_add=True)
    sent_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]
        indexes = [models.Index(fields=["status", "kind"])]

    def __str__(self) -> str:
        return f"{self.kind} {self.amount_cents}c to {self.worker} ({self.status})"
