"""Admin for what the platform learns: the segmenter models of each project and the training runs.

Imported by tasks.admin (``from tasks import admin_learning  # noqa: F401``). Both lists are
read-only: models come from training runs, runs from the project action "Train a segmenter". A
manager acts on models through the list's actions: pin one (it becomes active and stays so whatever
later runs score), unpin, or roll back to what was active before (``tasks.actions.training.registry``).
"""

from __future__ import annotations

import json

from django.contrib import admin, messages
from django.utils.html import format_html

from sane.errors import InputError
from tasks.actions.training import registry
from tasks.models import SegmenterModel, TrainingRun


def _pretty(value) -> str:
    return format_html("<pre style='white-space: pre-wrap'>{}</pre>", json.dumps(value or {}, indent=2, sort_keys=True))


def _pct(value) -> str:
    return "-" if value is None else f"{100 * float(value):.1f}%"


def heldback_score(model: SegmenterModel, key: str) -> tuple[float | None, float | None]:
    """(score, spread) of ``key`` on the project's held-back frames as the model is deployed."""
    scores = model.scores or {}
    deployed = scores.get("deployed") or {}
    value = deployed.get(key)
    if value is None:  # scored without a deployment record: what its one-click segmenter measured
        value = ((scores.get("heldback") or {}).get(model.oneclick_segmenter) or {}).get(key)
    return value, (scores.get("spread") or {}).get(key)


def _score_cell(model: SegmenterModel, key: str) -> str:
    value, spread = heldback_score(model, key)
    if value is None:
        return "-"
    return _pct(value) if spread is None else f"{_pct(value)} ± {100 * float(spread):.1f}"


@admin.register(SegmenterModel)
class SegmenterModelAdmin(admin.ModelAdmin):
    list_display = ("project", "loss", "short_version", "status", "active", "pinned", "oneclick_recall",
                    "proposal_ap", "oneclick_segmenter", "created_at")
    list_filter = ("project", "status", "active", "pinned", "loss")
    search_fields = ("version", "project__name")
    list_select_related = ("project", "training_run")
    readonly_fields = ("project", "version", "loss", "file", "status", "active", "pinned", "oneclick_segmenter",
                       "training_run", "created_at", "activated_at", "scores_view", "settings_view", "data_view")
    exclude = ("scores", "settings", "data")
    actions = ["pin_model", "unpin_model", "roll_back"]

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="version", ordering="version")
    def short_version(self, obj):
        return obj.version[:12]

    @admin.display(description="held-back one-click recall@0.5")
    def oneclick_recall(self, obj):
        return _score_cell(obj, "oneclick_recall_50")

    @admin.display(description="held-back proposal AP")
    def proposal_ap(self, obj):
        return _score_cell(obj, "proposal_ap")

    @admin.display(description="scores")
    def scores_view(self, obj):
        return _pretty(obj.scores)

    @admin.display(description="settings")
    def settings_view(self, obj):
        return _pretty(obj.settings)

    @admin.display(description="data and history")
    def data_view(self, obj):
        return _pretty(obj.data)

    @admin.action(description="Pin: make this model active and keep it whatever later runs score")
    def pin_model(self, request, queryset):
        models = list(queryset)
        if len(models) != 1:
            self.message_user(request, "select exactly one model to pin", messages.ERROR)
            return
        try:
            model = registry.pin(models[0], reason=f"pinned by {request.user}")
        except InputError as exc:
            self.message_user(request, f"cannot pin: {exc}", messages.ERROR)
            return
        self.message_user(request, f"{model} is active and pinned; frames no worker has started on are "
                                   "precomputed again with it", messages.SUCCESS)

    @admin.action(description="Unpin: later training runs may replace it again")
    def unpin_model(self, request, queryset):
        n = 0
        for model in queryset.filter(pinned=True):
            registry.unpin(model, reason=f"unpinned by {request.user}")
            n += 1
        self.message_user(request, f"{n} model(s) unpinned (they stay active until a run promotes another)",
                          messages.SUCCESS)

    @admin.action(description="Roll back: re-activate what the project used before its active model")
    def roll_back(self, request, queryset):
        projects = {m.project for m in queryset.select_related("project")}
        for project in sorted(projects, key=lambda p: p.name):
            before = registry.active_model(project)
            if before is None:
                self.message_user(request, f"{project}: no active model (it uses the geometric segmenter)",
                                  messages.WARNING)
                continue
            now = registry.roll_back(project, reason=f"rolled back by {request.user}")
            self.message_user(request, f"{project}: {before} rolled back; it now uses "
                                       f"{now if now is not None else 'the geometric segmenter'}", messages.SUCCESS)


@admin.register(TrainingRun)
class TrainingRunAdmin(admin.ModelAdmin):
    list_display = ("pk", "project", "state", "message", "checkpoint_step", "resumed", "outcome", "created_at",
                    "finished_at")
    list_filter = ("project", "status")
    search_fields = ("project__name", "message")
    list_select_related = ("project",)
    readonly_fields = ("project", "status", "progress", "message", "checkpoint", "checkpoint_step", "resumed",
                       "created_at", "started_at", "heartbeat_at", "finished_at", "settings_view", "result_view")
    exclude = ("settings", "result")

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="status", ordering="status")
    def state(self, obj):
        if obj.status in TrainingRun.ACTIVE:
            pct = int(obj.progress * 100)
            return format_html('{} <progress value="{}" max="100"></progress> {}%', obj.get_status_display(),
                               pct, pct)
        return obj.get_status_display()

    @admin.display(description="result")
    def outcome(self, obj):
        judged = (obj.result or {}).get("judged") or {}
        return judged.get("outcome") or "-"

    @admin.display(description="settings")
    def settings_view(self, obj):
        return _pretty(obj.settings)

    @admin.display(description="result")
    def result_view(self, obj):
        return _pretty(obj.result)
