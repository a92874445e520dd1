"""What is annotated: projects, their scenes and frames, and what precompute and the import put on a frame."""

from __future__ import annotations

import numpy as np
from django.core.exceptions import ValidationError
from django.core.files.storage import default_storage
from django.db import models

from sane.errors import InputError
from sane.scene import KITTI_CLASSES
from tasks.configurations import DEFAULT_CONFIGURATION, clean_configuration_list
from tasks.models.geometry import BoxGeometry


def default_ontology() -> list[str]:
    return list(KITTI_CLASSES)


class Project(models.Model):
    name = models.CharField(max_length=200, unique=True)
    description = models.TextField(blank=True)
    ontology = models.JSONField(default=default_ontology, help_text="class names workers may choose")
    oneclick_params = models.JSONField(
        "one-click overrides", default=dict, blank=True,
        help_text="overrides of the engine's one-click parameters (sane.oneclick.OneClickParams), a JSON object of "
                  "key: value; every key with its unit and default is listed in the admin's project form, and an "
                  "unknown key or a bad value is refused")
    tracking_params = models.JSONField(
        "tracking overrides", default=dict, blank=True,
        help_text="overrides of the engine's tracking parameters (sane.tracking.TrackingParams), a JSON object of "
                  "key: value; every key with its unit and default is listed in the admin's project form, and an "
                  "unknown key or a bad value is refused")
    default_tracker = models.CharField(max_length=20, default="guided",
                                       choices=[("guided", "guided"), ("motion", "motion"), ("copy", "copy")])
    assignments_per_task = models.PositiveSmallIntegerField(default=3)
    frames_per_task = models.PositiveSmallIntegerField(default=10, help_text="frame range of one HIT")
    gold_share = models.FloatField(default=0.1, help_text="share of frames in a task that are gold frames")
    reward_cents = models.PositiveIntegerField(default=50)
    holdback_share = models.FloatField(
        default=0.2, help_text="share of accepted frames never used for training: the segmenter's held-back test "
                               "(gold frames are always held back)")
    holdback_seed = models.IntegerField(default=0, help_text="seeds which accepted frames are held back")
    train_on_references = models.BooleanField(
        default=False, help_text="the imported reference boxes of this project's scenes may train its segmenter")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]

    def __str__(self) -> str:
        return self.name

    OVERRIDE_FIELDS = ("oneclick_params", "tracking_params")

    @staticmethod
    def overridden(field_name: str):
        """(engine parameter class, its name in messages) of an override field. Imported when first
        asked: the engine's one-click pulls in scipy, which loading the models does not need."""
        if field_name == "oneclick_params":
            from sane.oneclick import OneClickParams

            return OneClickParams, "one-click"
        if field_name == "tracking_params":
            from sane.tracking import TrackingParams

            return TrackingParams, "tracking"
        raise KeyError(field_name)

    def clean(self):
        """Every override key must be a parameter of the engine and its value of the parameter's type
        (and one the engine accepts): a typo would otherwise be ignored, or fail a worker's click."""
        from sane.paramdoc import check_overrides

        errors = {}
        for name in self.OVERRIDE_FIELDS:
            cls, label = self.overridden(name)
            try:
                check_overrides(cls, getattr(self, name), label)
            except InputError as exc:
                errors[name] = exc.reason
        if errors:
            raise ValidationError(errors)


class Experiment(models.Model):
    """A balanced design over tool configurations (the paper's Table 2): every task of the project is
    annotated under each configuration by different workers, and each worker meets the configurations
    equally often in a rotating order (a Latin square: ``tasks.actions.experiments``)."""

    project = models.OneToOneField(Project, on_delete=models.CASCADE, related_name="experiment")
    configurations = models.JSONField(default=list, help_text="the tool configurations compared, in order")
    assignments_per_configuration = models.PositiveSmallIntegerField(
        default=1, help_text="assignments of each task under each configuration (by different workers)")
    active = models.BooleanField(default=True, help_text=f"off: new assignments get {DEFAULT_CONFIGURATION}")
    description = models.TextField(blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    def __str__(self) -> str:
        return f"experiment of {self.project}: {', '.join(self.configurations or [])}"

    def clean(self):
        try:
            self.configurations = clean_configuration_list(self.configurations)
        except InputError as exc:
            raise ValidationError({"configurations": exc.reason}) from None
        if self.assignments_per_configuration < 1:
            raise ValidationError({"assignments_per_configuration": "at least one assignment per configuration"})

    @property
    def assignments_wanted(self) -> int:
        """Assignments each task needs: configurations x assignments per configuration."""
        return len(self.configurations or []) * int(self.assignments_per_configuration)


class Scene(models.Model):
    class Status(models.TextChoices):
        IMPORTED = "imported", "imported"
        QUEUED = "queued", "precompute queued"
        RUNNING = "running", "precomputing"
        READY = "ready", "ready"
        FAILED = "failed", "failed"

    project = models.ForeignKey(Project, on_delete=models.CASCADE, related_name="scenes")
    name = models.CharField(max_length=200)
    source = models.CharField(max_length=1000, help_text="the folder or generator it was imported from")
    layout = models.CharField(max_length=40)
    source_key = models.CharField(max_length=64, help_text="content hash: the same scene imports once")
    has_poses = models.BooleanField(default=False)
    frame_count = models.PositiveIntegerField(default=0)
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.IMPORTED)
    progress = models.FloatField(default=0.0, help_text="precompute progress, 0..1")
    status_message = models.TextField(blank=True)
    sensor_profile = models.JSONField(
        null=True, blank=True, default=None,
        help_text="the scanner as the scene's frames show it (sane.sensor.SensorProfile), measured at import; "
                  "empty for scenes imported before: measure it with the admin action or manage.py measure_sensors")
    created_at = models.DateTimeField(auto_now_add=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["project", "name"]
        constraints = [models.UniqueConstraint(fields=["project", "source_key"], name="scene_once_per_project")]

    def __str__(self) -> str:
        return f"{self.project}: {self.name}"


class Frame(models.Model):
    scene = models.ForeignKey(Scene, on_delete=models.CASCADE, related_name="frames")
    index = models.PositiveIntegerField(help_text="position in the scene, 0-based")
    frame_id = models.CharField(max_length=100, help_text="the source's own name")
    timestamp = models.FloatField(null=True, blank=True)
    pose = models.JSONField(null=True, blank=True, help_text="4x4 world_from_lidar, row-major")
    calib = models.JSONField(null=True, blank=True, help_text="camera-2 calibration when the source has it")
    point_file = models.FileField(upload_to="points/", max_length=500)
    point_count = models.PositiveIntegerField()
    payload_file = models.FileField(upload_to="payloads/", max_length=500, blank=True)
    payload_bytes = models.PositiveIntegerField(default=0)
    segmentation_file = models.FileField(upload_to="segmentation/", max_length=500, blank=True,
                                         help_text="gzip uint8 class id per point, from precompute")

    class Meta:
        ordering = ["scene", "index"]
        constraints = [models.UniqueConstraint(fields=["scene", "index"], name="frame_index_unique")]

    def __str__(self) -> str:
        return f"{self.scene.name} #{self.index} ({self.frame_id})"

    def pose_array(self) -> np.ndarray | None:
        return None if self.pose is None else np.asarray(self.pose, dtype=np.float64).reshape(4, 4)

    def load_points(self) -> np.ndarray:
        """The frame's stored cloud as float32 (N, 4)."""
        with default_storage.open(self.point_file.name, "rb") as fh:
            raw = fh.read()
        if len(raw) % 16:
            raise InputError("stored point file is corrupt (size not a multiple of 16 bytes)", self.point_file.name)
        return np.frombuffer(raw, dtype="<f4").reshape(-1, 4).copy()


class PrecomputeRun(models.Model):
    """One finished job per (frame or scene, step, model version): the idempotency key."""

    scene = models.ForeignKey(Scene, on_delete=models.CASCADE, related_name="precompute_runs")
    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, null=True, blank=True, related_name="precompute_runs")
    step = models.CharField(max_length=40)  # "frame" (segmentation + proposals) or "tracks"
    model_version = models.CharField(max_length=100)
    seconds = models.FloatField(default=0.0)
    info = models.JSONField(default=dict, blank=True)
    finished_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        constraints = [
            models.UniqueConstraint(fields=["scene", "frame", "step", "model_version"], name="precompute_once"),
            models.UniqueConstraint(fields=["scene", "step", "model_version"], condition=models.Q(frame=None),
                                    name="scene_precompute_once"),
        ]


class Proposal(BoxGeometry):
    class Kind(models.TextChoices):
        AUTO = "auto", "automatic box"
        TRACKED = "tracked", "tracked box"
        TRACK = "track", "track proposal"  # a refined box of a whole auto-labelled track (sane.autolabel)

    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="proposals")
    kind = models.CharField(max_length=20, choices=Kind.choices)
    ordinal = models.PositiveIntegerField(help_text="position among the frame's proposals of this run")
    track_key = models.IntegerField(null=True, blank=True, help_text="proposal track within the scene")
    class_name = models.CharField(max_length=50)
    score = models.FloatField(default=0.0)
    point_count = models.PositiveIntegerField(default=0)
    model_name = models.CharField(max_length=100)
    model_version = models.CharField(max_length=100)

    class Meta:
        ordering = ["frame", "kind", "ordinal"]
        constraints = [models.UniqueConstraint(fields=["frame", "kind", "model_version", "ordinal"],
                                               name="proposal_once")]


class ReferenceBox(BoxGeometry):
    """Imported or expert labels (gold); never sent to workers. DontCare regions are kept apart."""

    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="reference_boxes")
    class_name = models.CharField(max_length=50)
    track_id = models.IntegerField(default=-1)
    attrs = models.JSONField(default=dict, blank=True)

    class Meta:
        verbose_name = "reference box"
        verbose_name_plural = "reference boxes"
        ordering = ["frame", "id"]


class DontCareRegion(models.Model):
    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="dontcare_regions")
    bbox2d = models.JSONField(help_text="[x1, y1, x2, y2] in camera-2 pixels")
