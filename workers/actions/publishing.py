"""Publishing a project's tasks to a crowd backend: a plan with its cost first, then idempotent publishing.

A HIT offers the task's assignments (``tasks.actions.experiments.assignments_wanted``: configurations
x assignments per configuration under the project's active experiment).

A Publication row (with its UniqueRequestToken) is written and committed before the backend is called,
so a crash or a retry reuses the same token and never makes a second HIT.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from django.db import transaction
from django.urls import reverse
from django.utils import timezone

from tasks.actions.experiments import assignments_wanted
from tasks.models import AnnotationTask
from workers import backends, conf
from workers.backends.base import CrowdBackend, PublishSpec
from workers.errors import CrowdConfigError, CrowdError, CrowdUnavailable
from workers.models import CrowdPolicy, Publication, new_slug

log = logging.getLogger(__name__)

OPEN_TASK_STATUSES = (AnnotationTask.Status.DRAFT, AnnotationTask.Status.PUBLISHED)


def fee_backend(name: str, sandbox: bool, policy: CrowdPolicy | None = None) -> CrowdBackend:
    """A backend object good for fee estimates only (no client, no call)."""
    if name == "mturk":
        from workers.backends.mturk import MTurkBackend  # loads boto3: only when MTurk is used

        return MTurkBackend(None, sandbox=sandbox)
    if name == "prolific":
        from workers.backends.prolific import ProlificBackend

        return ProlificBackend(None, fee_rate=getattr(policy, "prolific_fee_rate", None))
    return backends.get_backend(name)


def prolific_refusal(policy: CrowdPolicy) -> str:
    """Why nothing may be published on Prolific yet ("" when it may): the fee must be known, the token set."""
    if policy.prolific_fee_rate is None:
        return (f"set Prolific's service fee in the crowd policy of {policy.project} (the rate your workspace's "
                "plan charges, e.g. 0.333) before publishing: the cost shown must include it")
    if not conf.prolific_token():
        return "no Prolific API token: set PROLIFIC_TOKEN in the server's environment (Prolific > API tokens)"
    return ""


@dataclass
class PlanItem:
    task: AnnotationTask
    max_assignments: int
    reward_cents: int
    fee_cents: int
    existing: Publication | None = None

    @property
    def action(self) -> str:
        if self.existing is None:
            return "create"
        return "keep" if self.existing.status in (Publication.Status.PUBLISHED, Publication.Status.EXPIRED) \
            else "retry"

    @property
    def cost_cents(self) -> int:
        return 0 if self.action == "keep" else (self.reward_cents + self.fee_cents) * self.max_assignments


@dataclass
class Plan:
    project: object
    backend: str
    sandbox: bool
    items: list[PlanItem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    fee_note: str = ""  # how the fee was reckoned (Prolific: the rate from the crowd policy)

    @property
    def to_publish(self) -> list[PlanItem]:
        return [i for i in self.items if i.action != "keep"]

    @property
    def total_cents(self) -> int:
        return sum(i.cost_cents for i in self.items)

    @property
    def assignments(self) -> int:
        return sum(i.max_assignments for i in self.to_publish)

    def digest(self) -> str:
        """What the manager saw in the dry run, in 12 characters: publishing with a stale digest is refused."""
        import hashlib

        rows = [(i.task.pk, i.action, i.max_assignments, i.reward_cents, i.fee_cents) for i in self.items]
        return hashlib.sha256(repr((self.backend, self.sandbox, rows)).encode()).hexdigest()[:12]

    def summary(self) -> str:
        where = self.backend + (" sandbox" if self.sandbox else "")
        return (f"{len(self.to_publish)} of {len(self.items)} task(s) of {self.project} to publish on {where}: "
                f"{self.assignments} assignment(s), cost ${self.total_cents / 100:.2f} (rewards and fees)")


def _tasks(project, tasks=None):
    qs = AnnotationTask.objects.filter(scene__project=project, status__in=OPEN_TASK_STATUSES) \
        .select_related("scene").order_by("scene__name", "frame_start")
    if tasks is not None:
        qs = qs.filter(pk__in=[t.pk for t in tasks])
    return list(qs)


def resolve_sandbox(backend_name: str, sandbox: bool | None) -> bool:
    """MTurk's sandbox unless told otherwise: ``None`` means the MTURK_SANDBOX setting (default true)."""
    if backend_name != "mturk":
        return False
    return conf.mturk_sandbox() if sandbox is None else bool(sandbox)


def plan_publication(project, backend_name: str, sandbox: bool | None = None, tasks=None) -> Plan:
    """What publishing would create and what it would cost; writes nothing, calls nothing."""
    sandbox = resolve_sandbox(backend_name, sandbox)
    policy = CrowdPolicy.for_project(project)
    reward = policy.effective_reward_cents()
    fees = fee_backend(backend_name, sandbox, policy)
    existing = {p.task_id: p for p in Publication.objects.filter(task__scene__project=project, backend=backend_name,
                                                                 sandbox=sandbox)}
    plan = Plan(project=project, backend=backend_name, sandbox=sandbox)
    if backend_name == "mturk" and not conf.site_url().startswith("https://"):
        plan.warnings.append(f"SANE_SITE_URL is {conf.site_url()!r}: MTurk only frames https:// pages")
    if backend_name == "prolific":
        if policy.prolific_fee_rate is not None:
            plan.fee_note = (f"Prolific service fee {policy.prolific_fee_rate * 100:.1f} % of each reward (the "
                             "crowd policy's setting; bonuses are charged the same rate)")
        refusal = prolific_refusal(policy)
        if refusal:
            plan.warnings.append(refusal)
        if not conf.site_url().startswith("https://") and not conf.setting_bool("PROLIFIC_ALLOW_HTTP", False):
            plan.warnings.append(f"SANE_SITE_URL is {conf.site_url()!r}: Prolific sends participants to a public "
                                 "https:// page")
    for task in _tasks(project, tasks):
        n = assignments_wanted(task)
        plan.items.append(PlanItem(task=task, max_assignments=n, reward_cents=reward,
                                   fee_cents=fees.fee_cents(reward, n), existing=existing.get(task.pk)))
    return plan


def start_url(backend_name: str, slug: str) -> str:
    name = {"mturk": "workers:mturk", "prolific": "workers:prolific"}.get(backend_name, "workers:start")
    return conf.site_url() + reverse(name, args=[slug])


def _record_attempt(task: AnnotationTask, backend: CrowdBackend, policy: CrowdPolicy) -> tuple[Publication, bool]:
    """The publication row, committed before the call; ``True`` when an earlier attempt may have landed."""
    with transaction.atomic():
        slug = new_slug()
        reward = policy.effective_reward_cents()
        n = assignments_wanted(task)
        pub, created = Publication.objects.select_for_update().get_or_create(
            task=task, backend=backend.name, sandbox=backend.sandbox,
            defaults={"slug": slug, "request_token": f"sane-{slug}", "reward_cents": reward,
                      "fee_cents": backend.fee_cents(reward, n), "max_assignments": n,
                      "assignment_duration_s": policy.assignment_duration_s, "lifetime_s": policy.lifetime_s,
                      "start_url": start_url(backend.name, slug)})
        if pub.status in (Publication.Status.PUBLISHED, Publication.Status.EXPIRED):
            return pub, False
        earlier = pub.attempts > 0
        pub.attempts += 1
        pub.status = Publication.Status.PENDING
        # a retry sends today's address (SANE_SITE_URL may have been corrected since the failed try);
        # the slug and the request token stay, so a HIT that did land is still found, never doubled
        pub.start_url = start_url(backend.name, pub.slug)
        pub.save(update_fields=["attempts", "status", "start_url"])
    return pub, earlier


def publish_task(task: AnnotationTask, backend: CrowdBackend, policy: CrowdPolicy | None = None) -> Publication:
    """Publish one task; publishing it again (or after a failure) never makes a second HIT."""
    policy = policy or CrowdPolicy.for_project(task.scene.project)
    pub, earlier = _record_attempt(task, backend, policy)
    if pub.status != Publication.Status.PENDING:
        return pub
    spec = PublishSpec(
        title=policy.effective_title(), description=policy.effective_description(), keywords=policy.keywords,
        reward_cents=pub.reward_cents, max_assignments=pub.max_assignments,
        assignment_duration_s=pub.assignment_duration_s, lifetime_s=pub.lifetime_s,
        auto_approval_delay_s=policy.auto_approval_delay_s, start_url=pub.start_url,
        request_token=pub.request_token, annotation=f"sane:{pub.slug}",
        qualification_requirements=list(policy.qualification_requirements or []) if backend.name == "mturk" else [],
        look_up_first=earlier, estimated_minutes=int(policy.estimated_minutes or 0))
    try:
        result = backend.publish(spec)
    except CrowdError as exc:
        Publication.objects.filter(pk=pub.pk).update(status=Publication.Status.FAILED, last_error=exc.message)
        log.error("publishing %s on %s failed: %s", task, backend.name, exc.message)
        raise
    pub.external_id = result.external_id
    pub.status = Publication.Status.PUBLISHED
    pub.published_at = pub.published_at or timezone.now()
    pub.expires_at = result.expires_at
    pub.response = {**(result.raw or {}), **({"preview_url": result.preview_url} if result.preview_url else {}),
                    "found_existing": result.found_existing}
    pub.last_error = ""
    pub.save()
    AnnotationTask.objects.filter(pk=task.pk, status=AnnotationTask.Status.DRAFT) \
        .update(status=AnnotationTask.Status.PUBLISHED)
    return pub


@dataclass
class PublishResult:
    plan: Plan
    published: list[Publication] = field(default_factory=list)
    errors: list[tuple[AnnotationTask, str]] = field(default_factory=list)


def publish_project(project, backend_name: str, sandbox: bool | None = None, dry_run: bool = False,
                    backend: CrowdBackend | None = None, tasks=None) -> PublishResult:
    """Plan, and unless ``dry_run`` publish every planned task; a failed task is reported, the rest go on."""
    plan = plan_publication(project, backend_name, sandbox, tasks)
    result = PublishResult(plan=plan)
    if dry_run or not plan.to_publish:
        return result
    policy = CrowdPolicy.for_project(project)
    if backend_name == "prolific" and prolific_refusal(policy):
        raise CrowdConfigError(prolific_refusal(policy))  # before any row: nothing half-made
    extra = {"policy": policy} if backend_name == "prolific" else {}  # Prolific's fee rate is the policy's
    backend = backend or backends.get_backend(backend_name, sandbox=plan.sandbox, **extra)
    for item in plan.to_publish:
        try:
            result.published.append(publish_task(item.task, backend, policy))
        except CrowdError as exc:
            result.errors.append((item.task, exc.message))
            if isinstance(exc, (CrowdConfigError, CrowdUnavailable)):
                break  # every other task would fail the same way
    return result


def backend_for(publication: Publication) -> CrowdBackend:
    if publication.backend == "prolific":
        policy = CrowdPolicy.for_project(publication.task.scene.project)
        return backends.get_backend(publication.backend, sandbox=publication.sandbox, policy=policy)
    return backends.get_backend(publication.backend, sandbox=publication.sandbox)


def expire_publication(publication: Publication, backend: CrowdBackend | None = None) -> Publication:
    """Stop offering the task; workers already on it may still submit."""
    if publication.status == Publication.Status.EXPIRED:
        return publication
    if publication.status == Publication.Status.PUBLISHED:
        (backend or backend_for(publication)).expire(publication.external_id)
    publication.status = Publication.Status.EXPIRED
    publication.expires_at = min(filter(None, [publication.expires_at, timezone.now()]))
    publication.save(update_fields=["status", "expires_at"])
    return publication
