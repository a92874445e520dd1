"""Admin for the QA module: reports, consensus boxes, and the export of accepted labels.

Imported by tasks.admin (``from tasks import admin_qa  # noqa: F401``). The export is an action on
the report list (the selected reports' scenes) and a form at admin/tasks/qareport/export/ (a whole
project); both answer with a zip of the files ``tasks.export`` writes.
"""

from __future__ import annotations

from django import forms
from django.contrib import admin, messages
from django.http import HttpResponse
from django.shortcuts import render
from django.urls import path, reverse
from django.utils.html import format_html
from django.utils.text import slugify

from sane.errors import InputError
from tasks.actions.qa import accept_boxes, run_task_qa
from tasks.export import FORMATS, export_zip
from tasks.models import ConsensusBox, Project, QAReport


def _zip_response(project: Project, fmt: str, scenes=None) -> HttpResponse:
    blob, summary = export_zip(project, fmt, scenes=scenes)
    response = HttpResponse(blob, content_type="application/zip")
    response["Content-Disposition"] = f'attachment; filename="{slugify(project.name) or "project"}-{fmt}.zip"'
    response["X-Sane-Export"] = f"{summary['frames']} frames, {summary['boxes']} boxes"
    if summary.get("skipped"):  # the zip's skipped.csv says why
        response["X-Sane-Export-Skipped"] = ", ".join(s["scene"] for s in summary["skipped"])
    return response


class ExportForm(forms.Form):
    project = forms.ModelChoiceField(queryset=Project.objects.all())
    format = forms.ChoiceField(choices=[(f, f) for f in FORMATS], initial="kitti-tracking")


@admin.register(QAReport)
class QAReportAdmin(admin.ModelAdmin):
    list_display = ("task", "created_at", "workers", "clusters", "result_boxes", "accepted", "consensus_iou",
                    "review_link")
    list_filter = ("task__scene__project", "task__status")
    search_fields = ("task__scene__name", "key")
    readonly_fields = ("task", "key", "created_at", "data")
    list_select_related = ("task__scene",)
    actions = ["export_kitti_tracking", "export_kitti_object", "export_json", "accept_majority", "rerun_qa"]

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="workers")
    def workers(self, obj):
        return len(obj.data.get("workers", []))

    @admin.display(description="clusters")
    def clusters(self, obj):
        return len(obj.data.get("clusters", []))

    @admin.display(description="majority boxes")
    def result_boxes(self, obj):
        return sum(bool(c.get("in_result")) for c in obj.data.get("clusters", []))

    @admin.display(description="accepted")
    def accepted(self, obj):
        return obj.boxes.filter(accepted=True).count()

    @admin.display(description="consensus IoU vs gold")
    def consensus_iou(self, obj):
        g = obj.data.get("consensus_gold") or {}
        return f"{100 * g['mean_iou']:.1f}%" if g.get("objects") else "-"

    @admin.display(description="review")
    def review_link(self, obj):
        try:
            url = reverse("review:task", args=[obj.task_id])
        except Exception:  # noqa: BLE001 - the review urls are not included in this project
            return "-"
        return format_html('<a href="{}">review</a>', url)

    def get_urls(self):
        return [path("export/", self.admin_site.admin_view(self.export_view), name="tasks_qareport_export")] \
            + super().get_urls()

    def export_view(self, request):
        form = ExportForm(request.POST or None)
        error = ""
        if request.method == "POST" and form.is_valid():
            try:
                return _zip_response(form.cleaned_data["project"], form.cleaned_data["format"])
            except InputError as exc:
                error = f"cannot export: {exc}"
        context = {**self.admin_site.each_context(request), "form": form, "error": error, "opts": self.model._meta,
                   "title": "Export accepted labels"}
        return render(request, "review/admin_export.html", context, status=400 if error else 200)

    def _export(self, request, queryset, fmt):
        projects = {r.task.scene.project for r in queryset.select_related("task__scene__project")}
        if len(projects) != 1:
            self.message_user(request, "select the reports of one project", messages.ERROR)
            return None
        scenes = sorted({r.task.scene for r in queryset}, key=lambda s: s.name)
        try:
            return _zip_response(projects.pop(), fmt, scenes=scenes)
        except InputError as exc:
            self.message_user(request, f"cannot export: {exc}", messages.ERROR)
            return None

    @admin.action(description="Export accepted labels of these scenes: KITTI tracking (label_02)")
    def export_kitti_tracking(self, request, queryset):
        return self._export(request, queryset, "kitti-tracking")

    @admin.action(description="Export accepted labels of these scenes: KITTI object (label_2)")
    def export_kitti_object(self, request, queryset):
        return self._export(request, queryset, "kitti-object")

    @admin.action(description="Export accepted labels of these scenes: JSON")
    def export_json(self, request, queryset):
        return self._export(request, queryset, "json")

    @admin.action(description="Accept the majority consensus boxes")
    def accept_majority(self, request, queryset):
        n = sum(accept_boxes(report, user=request.user) for report in queryset)
        self.message_user(request, f"{n} box(es) accepted", messages.SUCCESS)

    @admin.action(description="Run QA again (a no-op where the report is current)")
    def rerun_qa(self, request, queryset):
        outs = [run_task_qa(tid) for tid in sorted(set(queryset.values_list("task_id", flat=True)))]
        made = sum(not o.get("skipped") for o in outs)
        self.message_user(request, f"{made} new report(s), {len(outs) - made} unchanged", messages.SUCCESS)


@admin.register(ConsensusBox)
class ConsensusBoxAdmin(admin.ModelAdmin):
    list_display = ("report", "frame", "cluster", "track_id", "class_name", "agreement", "source", "accepted")
    list_filter = ("accepted", "source", "class_name", "report__task__scene__project")
    search_fields = ("report__task__scene__name", "class_name")
    list_select_related = ("report__task__scene", "frame__scene")

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False
