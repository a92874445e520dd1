"""The annotation data model: projects, scenes, frames, proposals, reference labels, HITs, boxes.

Write logic lives in ``tasks.actions``; these classes only describe the data and its invariants.
Boxes everywhere use the engine's layout [x, y, z, l, w, h, yaw] in the frame's LiDAR coordinates.
"""

from __future__ import annotations

import secrets
import uuid

import numpy as np
from django.conf import settings
from django.core.exceptions import ValidationError
from django.db import models

from sane.errors import InputError
from sane.scene import KITTI_CLASSES
from tasks.configurations import CONFIGURATIONS, DEFAULT_CONFIGURATION, clean_configuration_list


def default_ontology() -> list[str]:
    return list(KITTI_CLASSES)


class BoxGeometry(models.Model):
    """The seven numbers of a box, shared by every kind of box."""

    x = models.FloatField()
    y = models.FloatField()
    z = models.FloatField()
    length = models.FloatField()
    width = models.FloatField()
    height = models.FloatField()
    yaw = models.FloatField()

    class Meta:
        abstract = True

    GEOMETRY_FIELDS = ("x", "y", "z", "length", "width", "height", "yaw")

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, f) for f in self.GEOMETRY_FIELDS], dtype=np.float64)

    def __str__(self) -> str:
        name = getattr(self, "class_name", "") or self._meta.verbose_name
        track = getattr(self, "track_id", None)
        track = f" {track}" if track is not None and track >= 0 else ""
        return f"{name}{track} at ({self.x:.1f}, {self.y:.1f}) — {self._meta.verbose_name} {self.pk}"

    @classmethod
    def geometry_kwargs(cls, box) -> dict:
        values = [float(v) for v in np.asarray(box, dtype=np.float64).reshape(7)]
        return dict(zip(cls.GEOMETRY_FIELDS, values))


class Project(models.Model):
    name = models.CharField(max_length=200, unique=True)
    description = models.TextField(blank=True)
    ontology = models.JSONField(default=default_ontology, help_text="class names workers may choose")
    oneclick_params = models.JSONField(default=dict, blank=True, help_text="overrides of OneClickParams")
    tracking_params = models.JSONField(default=dict, blank=True, help_text="overrides of TrackingParams")
    default_tracker = models.CharField(max_length=20, default="guided",
                                       choices=[("guided", "guided"), ("motion", "motion"), ("copy", "copy")])
    assignments_per_task = models.PositiveSmallIntegerField(default=3)
    frames_per_task = models.PositiveSmallIntegerField(default=10, help_text="frame range of one HIT")
    gold_share = models.FloatField(default=0.1, help_text="share of frames in a task that are gold frames")
    reward_cents = models.PositiveIntegerField(default=50)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]

    def __str__(self) -> str:
        return self.name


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


class AnnotationTask(models.Model):
    """The unit of work published as a HIT: a frame range of one scene."""

    class Status(models.TextChoices):
        DRAFT = "draft", "draft"
        PUBLISHED = "published", "published"
        COMPLETE = "complete", "all assignments submitted"
        REVIEWED = "reviewed", "reviewed"

    scene = models.ForeignKey(Scene, on_delete=models.CASCADE, related_name="tasks")
    frame_start = models.PositiveIntegerField()
    frame_end = models.PositiveIntegerField(help_text="inclusive")
    gold_frames = models.JSONField(default=list, blank=True, help_text="frame indices scored against references")
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.DRAFT)
    assignments_wanted = models.PositiveSmallIntegerField(default=3)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["scene", "frame_start"]
        constraints = [models.UniqueConstraint(fields=["scene", "frame_start", "frame_end"], name="task_range_once")]

    def __str__(self) -> str:
        return f"{self.scene.name} frames {self.frame_start}-{self.frame_end}"


class Annotator(models.Model):
    """Who annotated, as the work knows it: an outside (crowd) annotator.

    The work owns this identity so it can weigh, name and refuse annotators without knowing the
    crowd: the crowd app's ``Worker`` points here, and the crowd's trust policy moves ``trust``
    after each QA report. Staff annotators are auth users (``Assignment.user``) and need no row.
    """

    label = models.CharField(max_length=200, help_text="name shown in QA reports and on the review page")
    trust = models.FloatField(default=0.5, help_text="0..1: weight of this annotator's boxes in the consensus")
    blocked = models.BooleanField(default=False, help_text="may not open or change any assignment")
    blocked_reason = models.CharField(max_length=500, blank=True)
    simulated = models.BooleanField(default=False, help_text="a program, not a person (simulate_annotators): "
                                                             "marked as simulated in the reports")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["label", "pk"]

    def __str__(self) -> str:
        return self.label or f"annotator {self.pk}"


def new_token() -> str:
    return secrets.token_urlsafe(24)


class Assignment(models.Model):
    """A worker's attempt at a task."""

    class Status(models.TextChoices):
        ASSIGNED = "assigned", "assigned"
        IN_PROGRESS = "in_progress", "in progress"
        SUBMITTED = "submitted", "submitted"
        APPROVED = "approved", "approved"
        REJECTED = "rejected", "rejected"
        EXPIRED = "expired", "expired"

    task = models.ForeignKey(AnnotationTask, on_delete=models.CASCADE, related_name="assignments")
    annotator = models.ForeignKey(Annotator, on_delete=models.PROTECT, null=True, blank=True,
                                  related_name="assignments", help_text="outside (crowd) annotator")
    user = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, null=True, blank=True,
                             related_name="assignments", help_text="staff annotator (instead of a crowd annotator)")
    token = models.CharField(max_length=64, unique=True, default=new_token)
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.ASSIGNED)
    # no choices: older values (all, manual, feature lists) stay valid, read by tasks.configurations
    tool_config = models.CharField(max_length=50, default=DEFAULT_CONFIGURATION, help_text=(
        f"the tool configuration ({', '.join(CONFIGURATIONS)}): what the tool enables; a row of Tables 1 and 2"))
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    submitted_at = models.DateTimeField(null=True, blank=True)
    active_seconds = models.FloatField(default=0.0)
    # what the annotation tool records (submit requires every frame of the range visited)
    visited_frames = models.JSONField(default=list, blank=True, help_text="frame indices the annotator opened")
    last_frame = models.PositiveIntegerField(null=True, blank=True, help_text="where the annotator left off")
    # QA results (filled by the QA job)
    agreement_iou = models.FloatField(null=True, blank=True, help_text="mean IoU with the consensus")
    gold_iou = models.FloatField(null=True, blank=True, help_text="mean IoU against gold frames")
    gold_recall = models.FloatField(null=True, blank=True, help_text="recall@0.5 against gold frames")

    class Meta:
        ordering = ["task", "created_at"]

    def __str__(self) -> str:
        who = self.annotator or self.user or "nobody yet"
        return f"assignment {self.pk} of {who} ({self.get_status_display()})"


class Box(BoxGeometry):
    """An assignment's box on a frame; every save bumps ``version`` (stale writes are refused)."""

    class Source(models.TextChoices):
        MANUAL = "manual", "drawn by hand"
        ONE_CLICK = "one_click", "one-click"
        TRACKED = "tracked", "tracked"
        PROPOSAL = "proposal", "accepted proposal"

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="boxes")
    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="boxes")
    uid = models.UUIDField(default=uuid.uuid4, editable=False,
                           help_text="made by the browser, so a retried create never makes a second box")
    track_id = models.IntegerField()
    class_name = models.CharField(max_length=50)
    source = models.CharField(max_length=20, choices=Source.choices)
    locked = models.BooleanField(default=False)
    version = models.PositiveIntegerField(default=1)
    deleted = models.BooleanField(default=False)
    interpolated = models.BooleanField(
        default=False, help_text="filled between two keyframes by the tool, not yet touched or confirmed by the "
                                 "annotator (any later edit clears it)")
    created_at = models.DateTimeField(auto_now_add=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        verbose_name = "box"
        verbose_name_plural = "boxes"
        ordering = ["assignment", "frame", "track_id"]
        constraints = [
            models.UniqueConstraint(fields=["assignment", "frame", "track_id"], condition=models.Q(deleted=False),
                                    name="one_live_box_per_track_and_frame"),
            models.UniqueConstraint(fields=["assignment", "uid"], name="box_uid_once_per_assignment"),
        ]


class AnnotationEvent(models.Model):
    """What the annotator did and when: the raw material of time-per-object."""

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="events")
    frame = models.ForeignKey(Frame, on_delete=models.SET_NULL, null=True, blank=True)
    box = models.ForeignKey(Box, on_delete=models.SET_NULL, null=True, blank=True)
    kind = models.CharField(max_length=40)
    data = models.JSONField(default=dict, blank=True)
    client_time = models.DateTimeField(null=True, blank=True)
    at = models.DateTimeField(auto_now_add=True)
    uid = models.CharField(max_length=64, blank=True, default="",
                           help_text="the browser's id of the event, so a resent batch is stored once")

    class Meta:
        ordering = ["assignment", "at"]
        indexes = [models.Index(fields=["assignment", "kind"])]
        constraints = [models.UniqueConstraint(fields=["assignment", "uid"], condition=~models.Q(uid=""),
                                               name="event_uid_once_per_assignment")]


class ToolSettings(models.Model):
    """An annotator's tool settings (one-click radius, tracker, point size...), kept across assignments.

    Owned by the outside annotator, else by the staff user, else by the assignment itself.
    """

    annotator = models.OneToOneField(Annotator, on_delete=models.CASCADE, null=True, blank=True,
                                     related_name="tool_settings")
    user = models.OneToOneField(settings.AUTH_USER_MODEL, on_delete=models.CASCADE, null=True, blank=True,
                                related_name="tool_settings")
    assignment = models.OneToOneField(Assignment, on_delete=models.CASCADE, null=True, blank=True,
                                      related_name="tool_settings")
    data = models.JSONField(default=dict, blank=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        verbose_name_plural = "tool settings"


class QAReport(models.Model):
    """The QA module's verdict on a task: consensus, agreement, gold scores (sane.qa's output)."""

    task = models.ForeignKey(AnnotationTask, on_delete=models.CASCADE, related_name="qa_reports")
    key = models.CharField(max_length=100, help_text="submissions and engine version it was computed from")
    data = models.JSONField(default=dict)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        verbose_name = "QA report"
        verbose_name_plural = "QA reports"
        ordering = ["task", "-created_at"]
        constraints = [models.UniqueConstraint(fields=["task", "key"], name="qa_report_once")]

    def __str__(self) -> str:
        return f"QA report {self.pk} of {self.task}"


class ConsensusBox(BoxGeometry):
    """A box of a task's result: the workers' consensus, or a reviewer's fix of it."""

    class Source(models.TextChoices):
        CONSENSUS = "consensus", "consensus"
        REVIEWER = "reviewer", "fixed by a reviewer"

    report = models.ForeignKey(QAReport, on_delete=models.CASCADE, related_name="boxes")
    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="consensus_boxes")
    cluster = models.IntegerField()
    track_id = models.IntegerField(default=-1)
    class_name = models.CharField(max_length=50)
    agreement = models.FloatField(default=0.0, help_text="share of workers whose box matched")
    source = models.CharField(max_length=20, choices=Source.choices, default=Source.CONSENSUS)
    accepted = models.BooleanField(default=False)

    class Meta:
        verbose_name = "consensus box"
        verbose_name_plural = "consensus boxes"
        ordering = ["report", "frame", "cluster"]
