"""The work on a scene: HITs, who does them, their attempts and what the annotators drew and did."""

from __future__ import annotations

import secrets
import uuid

from django.conf import settings
from django.db import models

from tasks.configurations import CONFIGURATIONS, DEFAULT_CONFIGURATION
from tasks.models.geometry import BoxGeometry
from tasks.models.scenes import Frame, Scene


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
    skilled = models.BooleanField(default=False, help_text="a skilled annotator (in-house, trained, or a simulated "
                                                           "skilled profile) reached through a crowd link: the "
                                                           "reports count them in the skilled group, not the crowd")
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
        TRACK = "track", "accepted track proposal"  # a box of a whole pre-labelled track (the ``auto`` tool)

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
