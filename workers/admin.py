"""Admin for the crowd: publish a project's tasks (dry run and cost first), HITs, crowd assignments with
bulk approve/reject/bonus with feedback, workers with their statistics, payments, policies.

Publishing is reached from three places that all lead into the one publish page (``publish_view``):
Crowd > HITs > "Publish tasks…", the project's page, and the annotation tasks list (an action on the
selected tasks). The work's admin cannot know the crowd (the import contracts), so this module
re-registers the work's project and task admins as subclasses that add the button and the action.

Thin: every write goes through ``workers.actions``; a backend error is shown to the manager as it is.
"""

from __future__ import annotations

from django import forms
from django.contrib import admin, messages
from django.db.models import IntegerField, OuterRef, Subquery, Sum
from django.db.models.functions import Coalesce
from django.shortcuts import redirect, render
from django.urls import path, reverse
from django.utils.html import format_html

from tasks.actions.annotators import set_blocked, set_simulated, set_skilled
from tasks.admin import AnnotationTaskAdmin, ProjectAdmin
from tasks.models import AnnotationTask, Project
from workers import conf
from workers.actions import decisions
from workers.actions.policy import apply_policy
from workers.actions.publishing import expire_publication, plan_publication, publish_project
from workers.actions.sync import sync_publication
from workers.backends import NAMES
from workers.errors import CrowdError
from workers.models import (
    CrowdAssignment,
    CrowdPolicy,
    Payment,
    Publication,
    QualificationResult,
    RejectionCategory,
    Worker,
)


def _dollars(cents) -> str:
    return f"${(cents or 0) / 100:.2f}"


class ReadOnly(admin.ModelAdmin):
    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


@admin.register(CrowdPolicy)
class CrowdPolicyAdmin(admin.ModelAdmin):
    list_display = ("project", "reward", "prolific_fee", "auto_approve", "auto_reject", "min_agreement_iou",
                    "min_gold_iou", "min_gold_recall", "bonus_cents", "max_assignments_per_worker")
    fieldsets = [
        ("Offer", {"fields": ["project", "title", "description", "keywords", "reward_cents", "assignment_duration_s",
                              "lifetime_s", "auto_approval_delay_s", "qualification_requirements"]}),
        ("Who may work", {"fields": ["max_assignments_per_worker", "required_qualification"]}),
        ("Completion (built-in links)", {"fields": ["completion_code", "completion_redirect_url"]}),
        ("Approval from QA", {"fields": ["auto_approve", "auto_reject", "min_agreement_iou", "min_gold_iou",
                                         "min_gold_recall", "min_trust", "qa_timeout_s", "reject_feedback"]}),
        ("Bonus", {"fields": ["bonus_cents", "bonus_min_agreement_iou", "bonus_reason"]}),
        ("Prolific", {"fields": ["prolific_fee_rate", "estimated_minutes", "prolific_rejection_category"],
                      "description": "Prolific's service fee is a setting of your workspace's plan: the dry run "
                                     "adds it to every reward, and nothing is published on Prolific without it. "
                                     "The API token comes from PROLIFIC_TOKEN in the server's environment."}),
    ]

    @admin.display(description="reward")
    def reward(self, obj):
        return _dollars(obj.effective_reward_cents())

    @admin.display(description="Prolific fee")
    def prolific_fee(self, obj):
        return "-" if obj.prolific_fee_rate is None else f"{obj.prolific_fee_rate * 100:.1f} %"


class PublishForm(forms.Form):
    project = forms.ModelChoiceField(queryset=Project.objects.all())
    backend = forms.ChoiceField(choices=[(n, n) for n in NAMES], initial="builtin")
    sandbox = forms.BooleanField(required=False, initial=conf.mturk_sandbox,
                                 help_text="MTurk only: the sandbox, no real money")
    tasks = forms.CharField(required=False, widget=forms.HiddenInput,
                            help_text="only these tasks of the project (ids, comma-separated); empty: all open tasks")

    def clean(self):
        data = super().clean()
        raw = (data.get("tasks") or "").strip()
        data["task_rows"] = None
        if not raw or data.get("project") is None:
            return data
        try:
            ids = sorted({int(v) for v in raw.split(",") if v.strip()})
        except ValueError:
            raise forms.ValidationError(f"tasks must be task ids separated by commas, not {raw!r}") from None
        rows = list(AnnotationTask.objects.filter(pk__in=ids).select_related("scene__project"))
        missing = sorted(set(ids) - {t.pk for t in rows})
        if missing:
            raise forms.ValidationError(f"no annotation task with id {', '.join(map(str, missing))}")
        others = [t for t in rows if t.scene.project_id != data["project"].pk]
        if others:
            raise forms.ValidationError(f"{len(others)} selected task(s) belong to another project than "
                                        f"{data['project']}: choose that project, or publish one project at a time")
        data["task_rows"] = rows
        return data


def publish_url(project=None, tasks=None) -> str:
    """The one publish page, for a project or a selection of its tasks."""
    query = []
    if project is not None:
        query.append(f"project={project.pk}")
    if tasks:
        query.append("tasks=" + ",".join(str(t.pk) for t in tasks))
    return reverse("admin:workers_publication_publish") + ("?" + "&".join(query) if query else "")


@admin.register(Publication)
class PublicationAdmin(ReadOnly):
    # the start link second, so it is on screen; backend + sandbox and assignments in / wanted share a column
    list_display = ("task", "link", "where", "status", "external_id", "reward", "assignment_count", "cost",
                    "published_at")
    list_filter = ("backend", "sandbox", "status", "task__scene__project")
    search_fields = ("external_id", "slug", "task__scene__name")
    list_select_related = ("task__scene",)
    actions = ["sync_now", "expire"]
    change_list_template = "workers/admin/publication_change_list.html"

    @admin.display(description="reward")
    def reward(self, obj):
        return _dollars(obj.reward_cents)

    @admin.display(description="cost (all assignments)")
    def cost(self, obj):
        return _dollars(obj.cost_cents())

    @admin.display(description="assignments (in / wanted)")
    def assignment_count(self, obj):
        return f"{obj.crowd_assignments.count()} / {obj.max_assignments}"

    @admin.display(description="backend", ordering="backend")
    def where(self, obj):
        return f"{obj.backend} sandbox" if obj.sandbox else obj.backend

    @admin.display(description="start link")
    def link(self, obj):
        return format_html('<a href="{}" title="{}">open</a>', obj.start_url, obj.start_url) if obj.start_url else "-"

    @admin.action(description="Sync assignments from the backend")
    def sync_now(self, request, queryset):
        for pub in queryset:
            try:
                s = sync_publication(pub)
                self.message_user(request, f"{pub}: {s['seen']} seen, {s['created']} new, "
                                           f"{s['decided_remotely']} decided at the backend", messages.SUCCESS)
            except CrowdError as exc:
                self.message_user(request, f"{pub}: {exc.message}", messages.ERROR)

    @admin.action(description="Expire (stop offering)")
    def expire(self, request, queryset):
        for pub in queryset:
            try:
                expire_publication(pub)
            except CrowdError as exc:
                self.message_user(request, f"{pub}: {exc.message}", messages.ERROR)
        self.message_user(request, "expired", messages.SUCCESS)

    def get_urls(self):
        return [path("publish/", self.admin_site.admin_view(self.publish_view), name="workers_publication_publish")] \
            + super().get_urls()

    def publish_view(self, request):
        """Step 1: choose project and backend; step 2: the dry run (what and what it costs); step 3: publish.
        With ``tasks`` (from the annotation tasks list) only those tasks are planned and published."""
        initial = {"project": request.GET.get("project"), "tasks": request.GET.get("tasks", "")}
        form = PublishForm(request.POST or None, initial=initial)
        plan = None
        if request.method == "POST" and form.is_valid():
            project, backend, sandbox = (form.cleaned_data[k] for k in ("project", "backend", "sandbox"))
            selected = form.cleaned_data["task_rows"]
            # Prolific spends real money with no sandbox: it publishes exactly the plan the manager saw
            stale = backend == "prolific" and request.POST.get("plan_digest") != plan_publication(
                project, backend, sandbox=sandbox, tasks=selected).digest()
            if request.POST.get("confirm") == "1" and stale:
                messages.error(request, "the plan changed since the dry run you saw (or none was seen): review "
                                        "it below and publish again")
            elif request.POST.get("confirm") == "1":
                try:
                    result = publish_project(project, backend, sandbox=sandbox, tasks=selected)
                except CrowdError as exc:
                    messages.error(request, f"nothing was published: {exc.message}")
                    return redirect(reverse("admin:workers_publication_publish") + f"?project={project.pk}")
                for task, error in result.errors:
                    messages.error(request, f"{task}: {error}")
                if result.published:
                    messages.success(request, f"published {len(result.published)} task(s) on {backend}: their start "
                                              "links are below")
                if not result.published and not result.errors:
                    messages.info(request, "nothing to publish: every task is already published")
                return redirect(reverse("admin:workers_publication_changelist")
                                + f"?task__scene__project__id__exact={project.pk}")
            plan = plan_publication(project, backend, sandbox=sandbox, tasks=selected)
            if selected is not None:
                planned = {item.task.pk for item in plan.items}
                closed = [t for t in selected if t.pk not in planned]
                if closed:
                    plan.warnings.append(f"{len(closed)} selected task(s) are no longer open and are left out: "
                                         + ", ".join(f"{t} ({t.get_status_display()})" for t in closed))
        tasks_value = (request.POST or request.GET).get("tasks", "").strip()
        context = {**self.admin_site.each_context(request), "form": form, "plan": plan, "opts": self.model._meta,
                   "title": "Publish tasks to the crowd", "tasks_value": tasks_value,
                   "selected_count": len([v for v in tasks_value.split(",") if v.strip()])}
        return render(request, "workers/admin/publish.html", context)


class CrowdProjectAdmin(ProjectAdmin):
    """The project's page with "Publish tasks…" beside "Import scenes"."""

    def object_tools(self, request, obj):
        return super().object_tools(request, obj) + [("Publish tasks…", publish_url(obj))]


class CrowdAnnotationTaskAdmin(AnnotationTaskAdmin):
    """The annotation tasks list with an action that publishes the selected tasks (the one publish page)."""

    actions = [*AnnotationTaskAdmin.actions, "publish_selected"]

    @admin.action(description="Publish selected tasks to the crowd… (dry run and cost first)")
    def publish_selected(self, request, queryset):
        projects = {t.scene.project for t in queryset.select_related("scene__project")}
        if len(projects) != 1:
            self.message_user(request, f"the selected tasks belong to {len(projects)} projects: select the tasks of "
                                       "one project (filter the list by project) and publish again", messages.ERROR)
            return None
        return redirect(publish_url(projects.pop(), queryset.order_by("pk")))


for model, model_admin in ((Project, CrowdProjectAdmin), (AnnotationTask, CrowdAnnotationTaskAdmin)):
    admin.site.unregister(model)
    admin.site.register(model, model_admin)


class DecisionForm(forms.Form):
    feedback = forms.CharField(widget=forms.Textarea(attrs={"rows": 3, "cols": 80}), required=False,
                               help_text="what the worker is told (required to reject; Prolific: 100 characters "
                                         "at least)")
    rejection_category = forms.ChoiceField(required=False, help_text="Prolific only: the rejection's category",
                                           choices=[("", "the crowd policy's category"),
                                                    *RejectionCategory.choices])
    amount_cents = forms.IntegerField(min_value=1, required=False, help_text="bonus only")


def _decision_page(modeladmin, request, queryset, action: str, title: str, needs_feedback: bool, bonus: bool):
    """The intermediate page of a bulk decision: feedback (and amount), then apply."""
    form = DecisionForm(request.POST if "apply" in request.POST else None)
    if "apply" in request.POST and form.is_valid():
        feedback = form.cleaned_data["feedback"].strip()
        amount = form.cleaned_data.get("amount_cents")
        if needs_feedback and not feedback:
            form.add_error("feedback", "feedback is required")
        elif bonus and not amount:
            form.add_error("amount_cents", "an amount is required")
        else:
            done = 0
            for crowd in queryset.select_related("assignment"):
                try:
                    if action == "approve":
                        decisions.approve(crowd.assignment, feedback, by=request.user.get_username(),
                                          reason="approved in the admin")
                    elif action == "reject":
                        decisions.reject(crowd.assignment, feedback, by=request.user.get_username(),
                                         reason="rejected in the admin",
                                         category=form.cleaned_data.get("rejection_category") or "")
                    else:
                        decisions.send_bonus(crowd.assignment, amount, feedback or "Thank you for your work.",
                                             label=f"admin{amount}")
                    done += 1
                except CrowdError as exc:
                    modeladmin.message_user(request, f"{crowd}: {exc.message}", messages.ERROR)
            modeladmin.message_user(request, f"{title}: {done} of {queryset.count()} done", messages.SUCCESS)
            return None
    context = {**modeladmin.admin_site.each_context(request), "form": form, "items": queryset, "action": action,
               "title": title, "opts": modeladmin.model._meta, "needs_feedback": needs_feedback, "bonus": bonus,
               "action_checkbox_name": admin.helpers.ACTION_CHECKBOX_NAME}
    return render(request, "workers/admin/decide.html", context)


@admin.register(CrowdAssignment)
class CrowdAssignmentAdmin(ReadOnly):
    list_display = ("external_id", "worker", "task", "backend", "status", "agreement", "gold_iou", "gold_recall",
                    "decision", "decision_state", "completion_code", "submitted_at")
    list_filter = ("decision", "decision_state", "publication__backend", "assignment__status",
                   "publication__task__scene__project")
    search_fields = ("external_id", "completion_code", "assignment__annotator__worker__external_id")
    list_select_related = ("assignment__annotator__worker", "assignment__task__scene", "publication")
    actions = ["approve_selected", "reject_selected", "bonus_selected", "apply_policy_selected"]

    @admin.display(description="worker")
    def worker(self, obj):
        annotator = obj.assignment.annotator
        return getattr(annotator, "worker", None) if annotator else None

    @admin.display(description="task")
    def task(self, obj):
        return obj.assignment.task

    @admin.display(description="backend")
    def backend(self, obj):
        return obj.publication.backend + (" sandbox" if obj.publication.sandbox else "")

    @admin.display(description="status")
    def status(self, obj):
        return obj.assignment.status

    @admin.display(description="agreement IoU")
    def agreement(self, obj):
        return _fmt(obj.assignment.agreement_iou)

    @admin.display(description="gold IoU")
    def gold_iou(self, obj):
        return _fmt(obj.assignment.gold_iou)

    @admin.display(description="gold recall")
    def gold_recall(self, obj):
        return _fmt(obj.assignment.gold_recall)

    @admin.action(description="Approve selected (and pay the reward)…")
    def approve_selected(self, request, queryset):
        return _decision_page(self, request, queryset, "approve", "Approve", needs_feedback=False, bonus=False)

    @admin.action(description="Reject selected with feedback…")
    def reject_selected(self, request, queryset):
        return _decision_page(self, request, queryset, "reject", "Reject", needs_feedback=True, bonus=False)

    @admin.action(description="Pay a bonus to selected…")
    def bonus_selected(self, request, queryset):
        return _decision_page(self, request, queryset, "bonus", "Bonus", needs_feedback=False, bonus=True)

    @admin.action(description="Apply the project's approval policy (QA results)")
    def apply_policy_selected(self, request, queryset):
        counts: dict[str, int] = {}
        for crowd in queryset.select_related("assignment"):
            try:
                verdict = apply_policy(crowd.assignment)
                counts[verdict.action] = counts.get(verdict.action, 0) + 1
            except CrowdError as exc:
                self.message_user(request, f"{crowd}: {exc.message}", messages.ERROR)
        self.message_user(request, ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())) or "nothing done")


def _fmt(value):
    return "-" if value is None else f"{value:.3f}"


@admin.register(Worker)
class WorkerAdmin(admin.ModelAdmin):
    list_display = ("__str__", "backend", "external_id", "trust", "blocked", "simulated", "skilled", "n_assignments",
                    "n_submitted", "n_approved", "n_rejected", "agreement", "gold", "recall", "paid", "last_seen_at")
    list_filter = ("backend", "annotator__blocked", "annotator__simulated", "annotator__skilled")
    search_fields = ("external_id", "display_name")
    readonly_fields = ("backend", "external_id", "created_at", "last_seen_at")
    actions = ["block", "unblock", "mark_simulated", "mark_people", "mark_skilled", "mark_crowd"]

    def get_queryset(self, request):
        paid = Payment.objects.filter(worker=OuterRef("pk"), status=Payment.Status.SENT).values("worker") \
            .annotate(s=Sum("amount_cents")).values("s")
        return super().get_queryset(request).select_related("annotator").with_stats() \
            .annotate(paid_total=Coalesce(Subquery(paid, output_field=IntegerField()), 0))

    @admin.display(description="trust", ordering="annotator__trust")
    def trust(self, obj):
        return _fmt(obj.annotator.trust)

    @admin.display(description="blocked", boolean=True, ordering="annotator__blocked")
    def blocked(self, obj):
        return obj.annotator.blocked

    @admin.display(description="simulated", boolean=True, ordering="annotator__simulated")
    def simulated(self, obj):
        return obj.annotator.simulated

    @admin.display(description="skilled", boolean=True, ordering="annotator__skilled")
    def skilled(self, obj):
        return obj.annotator.skilled

    @admin.display(description="assignments", ordering="n_assignments")
    def n_assignments(self, obj):
        return obj.n_assignments

    @admin.display(description="submitted", ordering="n_submitted")
    def n_submitted(self, obj):
        return obj.n_submitted

    @admin.display(description="approved", ordering="n_approved")
    def n_approved(self, obj):
        return obj.n_approved

    @admin.display(description="rejected", ordering="n_rejected")
    def n_rejected(self, obj):
        return obj.n_rejected

    @admin.display(description="mean agreement", ordering="mean_agreement")
    def agreement(self, obj):
        return _fmt(obj.mean_agreement)

    @admin.display(description="mean gold IoU", ordering="mean_gold_iou")
    def gold(self, obj):
        return _fmt(obj.mean_gold_iou)

    @admin.display(description="mean gold recall", ordering="mean_gold_recall")
    def recall(self, obj):
        return _fmt(obj.mean_gold_recall)

    @admin.display(description="paid", ordering="paid_total")
    def paid(self, obj):
        return _dollars(obj.paid_total)

    @admin.action(description="Block selected workers")
    def block(self, request, queryset):
        set_blocked(queryset.values_list("annotator_id", flat=True), True,
                    reason=f"blocked by {request.user.get_username()}")

    @admin.action(description="Unblock selected workers")
    def unblock(self, request, queryset):
        set_blocked(queryset.values_list("annotator_id", flat=True), False)

    @admin.action(description="Mark selected workers as simulated (programs, marked in the reports)")
    def mark_simulated(self, request, queryset):
        set_simulated(queryset.values_list("annotator_id", flat=True), True)

    @admin.action(description="Mark selected workers as people (not simulated)")
    def mark_people(self, request, queryset):
        set_simulated(queryset.values_list("annotator_id", flat=True), False)

    @admin.action(description="Count selected workers as skilled annotators in the reports")
    def mark_skilled(self, request, queryset):
        set_skilled(queryset.values_list("annotator_id", flat=True), True)

    @admin.action(description="Count selected workers as crowd workers in the reports")
    def mark_crowd(self, request, queryset):
        set_skilled(queryset.values_list("annotator_id", flat=True), False)


@admin.register(Payment)
class PaymentAdmin(ReadOnly):
    list_display = ("key", "kind", "worker", "amount", "backend", "sandbox", "status", "attempts", "last_error",
                    "external_id", "pay_sent_at", "created_at", "sent_at")
    list_filter = ("kind", "status", "backend", "sandbox")
    search_fields = ("key", "worker__external_id")
    list_select_related = ("worker",)
    actions = ["retry"]

    @admin.display(description="amount")
    def amount(self, obj):
        return _dollars(obj.amount_cents)

    @admin.action(description="Retry unconfirmed payments (same key: never paid twice)")
    def retry(self, request, queryset):
        for payment in queryset.exclude(status=Payment.Status.SENT):
            try:
                decisions.retry_payment(payment)
            except CrowdError as exc:
                self.message_user(request, f"{payment.key}: {exc.message}", messages.ERROR)


@admin.register(QualificationResult)
class QualificationResultAdmin(admin.ModelAdmin):
    list_display = ("worker", "project", "name", "passed", "score", "updated_at")
    list_filter = ("name", "passed", "project")
    search_fields = ("worker__external_id", "name")
