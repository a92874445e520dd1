"""Admin for project managers: projects (and their segmenter), scenes (status, progress), frames, labels, tasks,
assignments."""

from __future__ import annotations

from django import forms
from django.contrib import admin, messages
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import path, reverse
from django.utils.html import format_html

from sane.errors import InputError
from sane.synthetic import SyntheticConfig, make_scene
from tasks.actions.annotation import scene_frame_note
from tasks.actions.experiments import apply_to_tasks
from tasks.actions.importing import LABEL_MODES, import_scenes, load_for_import
from tasks.actions.model_servers import enabled_server
from tasks.actions.segmenters import active_model
from tasks.actions.sensor import measure_scene
from tasks.actions.tasks import create_tasks_for_scene
from tasks.actions.training import runs as training_runs
from tasks.admin_experiments import AssignmentForm, ExperimentInline
from tasks.admin_params import override_help
from tasks.admin_sensor import profile_html
from tasks.jobs import queue_precompute, runs_in_process
from tasks.models import (
    AnnotationEvent,
    AnnotationTask,
    Assignment,
    Box,
    Frame,
    FrameImage,
    Project,
    Proposal,
    ReferenceBox,
    Scene,
)


class ReadOnlyAdmin(admin.ModelAdmin):
    """Machine- or import-made rows: visible, filterable, never edited by hand."""

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


LABEL_CHOICES = {
    "reference": "reference — the source's boxes are ground truth: gold frames score workers against them, "
                 "and reports compare with them",
    "proposals": "proposals — the source's boxes are offered to workers as proposals to accept or fix "
                 "(e.g. another tool's or a model's labels)",
    "ignore": "ignore — the source's boxes are not imported: workers start from the points alone",
}


class ImportForm(forms.Form):
    path = forms.CharField(required=False, help_text="a data folder (KITTI, JSON scenes, or point files such as "
                                                     ".las/.laz) or a JSON scene file on the server")
    labels = forms.ChoiceField(choices=[(m, LABEL_CHOICES.get(m, m)) for m in LABEL_MODES], initial="reference",
                               widget=forms.RadioSelect,
                               help_text="what the boxes that come with the data become")
    synthetic = forms.IntegerField(min_value=0, max_value=20, initial=0, help_text="synthetic scenes to add")
    synthetic_frames = forms.IntegerField(min_value=1, max_value=200, initial=10)

    def clean(self):
        data = super().clean()
        if not data.get("path", "").strip() and not data.get("synthetic"):
            raise forms.ValidationError("give a data path, or a number of synthetic scenes to add")
        return data


@admin.register(Project)
class ProjectAdmin(admin.ModelAdmin):
    list_display = ("name", "scene_count", "assignments_per_task", "experiment_summary", "gold_share",
                    "reward_cents", "segmenter", "created_at")
    search_fields = ("name", "description")
    inlines = [ExperimentInline]
    actions = ["train_segmenter"]

    @admin.display(description="segmenter")
    def segmenter(self, obj):
        """What precompute and one-click use for the project (docs/learning.md); an enabled model
        server gives the proposals (docs/model-server.md)."""
        server = enabled_server(obj)
        if server is not None:
            return f"proposals from model server {server.name} ({server.get_status_display()})"
        model = active_model(obj)
        if model is None:
            return "geometric"
        return f"{model.loss}-{model.version[:12]} ({model.oneclick_segmenter} one-click" \
               f"{', pinned' if model.pinned else ''})"

    @admin.action(description="Train a segmenter on the accepted labels (promoted only if it beats the current one)")
    def train_segmenter(self, request, queryset):
        for project in queryset:
            try:
                run = training_runs.start_training(project)
            except InputError as exc:  # busy (a run queued or running), bad settings, or nothing to train on
                self.message_user(request, f"{project}: {exc}", messages.ERROR)
            else:
                self.message_user(request, f"{project}: training run {run.pk} {run.get_status_display()}; "
                                           "progress shows under Training runs", messages.SUCCESS)

    @admin.display(description="experiment")
    def experiment_summary(self, obj):
        experiment = getattr(obj, "experiment", None)
        if experiment is None:
            return "-"
        state = "" if experiment.active else " (off)"
        return f"{', '.join(experiment.configurations)} x {experiment.assignments_per_configuration}{state}"

    def save_related(self, request, form, formsets, change):
        super().save_related(request, form, formsets, change)
        changed = apply_to_tasks(form.instance)
        if changed:
            self.message_user(request, f"{changed} draft task(s) now want the experiment's number of assignments")

    @admin.display(description="scenes")
    def scene_count(self, obj):
        return obj.scenes.count()

    def get_urls(self):
        return [path("<int:pk>/import/", self.admin_site.admin_view(self.import_view), name="tasks_project_import")] \
            + super().get_urls()

    def formfield_for_dbfield(self, db_field, request, **kwargs):
        """The override fields carry the engine's own list of their keys (units, defaults) as help."""
        field = super().formfield_for_dbfield(db_field, request, **kwargs)
        if db_field.name in Project.OVERRIDE_FIELDS and field is not None:
            field.help_text = override_help(db_field.name)
            field.widget.attrs.update({"rows": 3, "cols": 80})
        return field

    def import_view(self, request, pk):
        """Read everything first, then import; one message per outcome (imported, already there,
        failed). When nothing landed the form stays, with the reason, and nothing points onward."""
        project = get_object_or_404(Project, pk=pk)
        form = ImportForm(request.POST or None)
        error = ""
        if request.method == "POST" and form.is_valid():
            try:
                scenes = self._read_for_import(form.cleaned_data)
            except InputError as exc:
                error = f"Nothing imported: cannot read {exc}. Nothing was stored."
            else:
                error, target = self._import(request, project, scenes, form.cleaned_data["labels"])
                if target:
                    return redirect(target)
        context = {**self.admin_site.each_context(request), "form": form, "project": project, "error": error,
                   "title": f"Import scenes into {project}", "opts": self.model._meta}
        return render(request, "admin/tasks/import_scenes.html", context)

    @staticmethod
    def _read_for_import(data) -> list:
        scenes = []
        if data["path"]:
            scenes.extend(load_for_import(data["path"]))
        if data["synthetic"]:
            scenes.extend(make_scene(SyntheticConfig(seed=i, n_frames=data["synthetic_frames"] or 10))
                          for i in range(data["synthetic"]))
        return scenes

    def _import(self, request, project, scenes, labels) -> tuple[str, str]:
        """(error for the form, "" when something landed; where to go next, "" to stay on the form)."""
        results = import_scenes(project, scenes, labels)
        created = [r for r in results if r.created]
        existing = [r for r in results if not r.error and not r.created]
        failed = [r for r in results if r.error]
        reasons = "; ".join(f"{r.name}: {r.error}" for r in failed)
        if not created and not existing:
            return f"Nothing imported: {reasons}. Nothing of {'it' if len(failed) == 1 else 'them'} was stored.", ""
        scenes_url = reverse("admin:tasks_scene_changelist")
        if created:
            names = ", ".join(f"{r.name} ({r.scene.frame_count} frames)" for r in created)
            self.message_user(request, f"Imported {len(created)} scene(s): {names}. Next: select them below and run "
                                       "the action \"Precompute segmentation, proposals and tracks\", then \"Create "
                                       "annotation tasks\".", messages.SUCCESS)
        if existing:
            added = sum(r.images_added for r in existing)
            self.message_user(request, f"Already imported, nothing new: {', '.join(r.name for r in existing)}"
                                       + (f" ({added} camera image(s) added)" if added else "") + ".", messages.INFO)
        if failed:
            self.message_user(request, f"Not imported ({len(failed)} scene(s), nothing of them stored): {reasons}",
                              messages.ERROR)
        shown = created or existing
        return "", scenes_url + "?id__in=" + ",".join(str(r.scene.pk) for r in shown)

    def render_change_form(self, request, context, *args, obj=None, **kwargs):
        if obj is not None:
            context["sane_object_tools"] = self.object_tools(request, obj)
        return super().render_change_form(request, context, *args, obj=obj, **kwargs)

    def object_tools(self, request, obj) -> list[tuple[str, str]]:
        """(label, URL) buttons of the project's page; the crowd's admin adds "Publish tasks…"."""
        return [("Import scenes", reverse("admin:tasks_project_import", args=[obj.pk]))]


@admin.register(Scene)
class SceneAdmin(admin.ModelAdmin):
    # six short columns, so the list fits a 1280-1440 px window (status and progress share one column)
    list_display = ("name", "project", "layout", "frames", "state", "updated_at")
    list_filter = ("project", "layout", "status", "has_poses")
    search_fields = ("name", "source")
    readonly_fields = ("source", "layout", "source_key", "frame_count", "has_poses", "motion_frame", "sensor",
                       "status", "progress", "status_message", "created_at", "updated_at")
    exclude = ("sensor_profile",)  # shown as the readable "sensor" table, measured, never typed in
    actions = ["precompute", "create_tasks", "measure_sensor"]

    @admin.display(description="sensor (measured from the frames)")
    def sensor(self, obj):
        return profile_html(obj)

    @admin.display(description="tracked in")
    def motion_frame(self, obj):
        return scene_frame_note(obj)

    @admin.display(description="frames", ordering="frame_count")
    def frames(self, obj):
        return f"{obj.frame_count}{' + poses' if obj.has_poses else ''}"

    @admin.display(description="status", ordering="status")
    def state(self, obj):
        if obj.status in (Scene.Status.QUEUED, Scene.Status.RUNNING):
            pct = int(obj.progress * 100)
            return format_html('{} <progress value="{}" max="100"></progress> {}%', obj.get_status_display(),
                               pct, pct)
        if obj.status == Scene.Status.FAILED and obj.status_message:
            return format_html('{} <span title="{}">(why?)</span>', obj.get_status_display(), obj.status_message)
        return obj.get_status_display()

    @admin.action(description="Precompute segmentation, proposals and tracks")
    def precompute(self, request, queryset):
        scenes = list(queryset)
        for scene in scenes:
            queue_precompute(scene)  # returns at once; with no broker a background thread runs the jobs
        where = "running in the background" if runs_in_process() else "queued for the workers"
        self.message_user(request, f"precompute of {len(scenes)} scene(s) {where}: status and progress show "
                                   "in this list (reload it)")

    @admin.action(description="Measure the sensor profile (beams, field of view, mounting height, range, intensity)")
    def measure_sensor(self, request, queryset):
        for scene in queryset:
            try:
                profile = measure_scene(scene)
            except (InputError, OSError) as exc:  # no frames, or a stored point file gone or corrupt
                self.message_user(request, f"{scene.name}: sensor not measured: {exc}", messages.ERROR)
            else:
                self.message_user(request, f"{scene.name}: {profile.summary()}", messages.SUCCESS)

    @admin.action(description="Create annotation tasks (frame ranges of the project's size)")
    def create_tasks(self, request, queryset):
        made = sum(len(create_tasks_for_scene(scene)) for scene in queryset)
        self.message_user(request, f"{made} task(s) created", messages.SUCCESS)


class FrameImageInline(admin.TabularInline):
    """The frame's camera images as imported: read-only, each with a link to the image."""

    model = FrameImage
    extra = 0
    can_delete = False
    fields = ("camera", "size", "content_type", "byte_size", "view")
    readonly_fields = fields

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="size (px)")
    def size(self, obj):
        return f"{obj.width} x {obj.height}"

    @admin.display(description="image")
    def view(self, obj):
        return format_html('<a href="{}" target="_blank">open</a>',
                           reverse("review:frame_image", args=[obj.frame_id, obj.camera]))


@admin.register(Frame)
class FrameAdmin(ReadOnlyAdmin):
    list_display = ("scene", "index", "frame_id", "point_count", "payload_kb", "timestamp_s")
    inlines = [FrameImageInline]
    list_filter = ("scene__project", "scene")
    search_fields = ("frame_id", "scene__name")
    list_select_related = ("scene",)
    exclude = ("timestamp",)
    readonly_fields = ("timestamp_s",)

    @admin.display(description="timestamp (s)", ordering="timestamp")
    def timestamp_s(self, obj):
        """Rounded to the microsecond: a float's 0.30000000000000004 reads 0.3."""
        return "-" if obj.timestamp is None else f"{obj.timestamp:.6f}".rstrip("0").rstrip(".")

    @admin.display(description="payload (kB)")
    def payload_kb(self, obj):
        return round(obj.payload_bytes / 1024)


@admin.register(Proposal)
class ProposalAdmin(ReadOnlyAdmin):
    list_display = ("frame", "kind", "class_name", "track_key", "score", "point_count", "model_version")
    list_filter = ("kind", "class_name", "model_version", "frame__scene")
    search_fields = ("frame__scene__name", "class_name")
    list_select_related = ("frame__scene",)


@admin.register(ReferenceBox)
class ReferenceBoxAdmin(ReadOnlyAdmin):
    list_display = ("frame", "class_name", "track_id", "x", "y", "length", "width", "yaw")
    list_filter = ("class_name", "frame__scene__project", "frame__scene")
    search_fields = ("frame__scene__name", "class_name")
    list_select_related = ("frame__scene",)


class AssignmentInline(admin.TabularInline):
    model = Assignment
    form = AssignmentForm
    extra = 0
    fields = ("annotator", "user", "status", "tool_config", "started_at", "submitted_at")
    readonly_fields = ("started_at", "submitted_at")


@admin.register(AnnotationTask)
class AnnotationTaskAdmin(admin.ModelAdmin):
    list_display = ("scene", "frame_start", "frame_end", "status", "assignments_wanted", "created_at")
    list_filter = ("status", "scene__project")
    search_fields = ("scene__name",)
    inlines = [AssignmentInline]


@admin.register(Assignment)
class AssignmentAdmin(admin.ModelAdmin):
    list_display = ("task", "annotator", "user", "status", "tool_config", "started_at", "submitted_at")
    list_filter = ("status", "tool_config", "task__scene__project")
    search_fields = ("annotator__label", "user__username", "token")
    readonly_fields = ("token",)
    form = AssignmentForm


@admin.register(Box)
class BoxAdmin(ReadOnlyAdmin):
    list_display = ("assignment", "frame", "track_id", "class_name", "source", "locked", "version", "deleted")
    list_filter = ("source", "class_name", "locked", "deleted")


@admin.register(AnnotationEvent)
class AnnotationEventAdmin(ReadOnlyAdmin):
    list_display = ("assignment", "kind", "frame", "box", "at")
    list_filter = ("kind",)


# registers the QA reports, consensus boxes and label export; the segmenter models and training runs
from tasks import admin_learning, admin_model_servers, admin_qa  # noqa: E402,F401
