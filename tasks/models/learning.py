"""What the platform learns from its own labels: training runs of a project's segmenter and the
registry of the models they produced (issue 19).

A model is named by the hash of its file (``version``). At most one model per project is
``active``: the one precompute and one-click use for that project's scenes; none active means the
geometric segmenter. A model becomes active by promotion (it beat the active one on the project's
held-back frames by more than the run-to-run spread) or because a manager pinned it; a pinned
model stays active whatever later runs score, until it is unpinned or another is pinned.
"""

from __future__ import annotations

from django.db import models
from django.db.models import Q

from tasks.models.scenes import Project


class TrainingRun(models.Model):
    """One training job of a project: resumable from its last checkpoint (kept in storage)."""

    class Status(models.TextChoices):
        QUEUED = "queued", "queued"
        RUNNING = "running", "training"
        DONE = "done", "done"
        FAILED = "failed", "failed"

    ACTIVE = (Status.QUEUED, Status.RUNNING)

    project = models.ForeignKey(Project, on_delete=models.CASCADE, related_name="training_runs")
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.QUEUED)
    settings = models.JSONField(default=dict, blank=True,
                                help_text="training settings: loss, steps, seeds, synthetic frames, shared data")
    progress = models.FloatField(default=0.0, help_text="0..1 over all seeds and the held-back scoring")
    message = models.CharField(max_length=1000, blank=True, help_text="what it is doing, or why it failed")
    checkpoint = models.CharField(max_length=500, blank=True, help_text="storage name of the last checkpoint")
    checkpoint_step = models.PositiveIntegerField(default=0, help_text="optimisation steps the checkpoint holds")
    resumed = models.PositiveIntegerField(default=0, help_text="times it resumed after a lost worker")
    result = models.JSONField(default=dict, blank=True, help_text="scores, spreads and the promotion decision")
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    heartbeat_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]
        constraints = [models.UniqueConstraint(
            fields=["project"], condition=Q(status__in=["queued", "running"]),
            name="one_active_training_run_per_project")]

    def __str__(self) -> str:
        return f"training run {self.pk} of {self.project} ({self.status})"


class SegmenterModel(models.Model):
    """A trained segmenter of a project: its file, the data it saw, its settings and its scores."""

    class Status(models.TextChoices):
        CANDIDATE = "candidate", "candidate (not yet decided)"
        PROMOTED = "promoted", "promoted"
        REJECTED = "rejected", "not promoted"
        SHIPPED = "shipped", "shipped with the platform"

    project = models.ForeignKey(Project, on_delete=models.CASCADE, related_name="segmenter_models")
    version = models.CharField(max_length=64, help_text="sha256 of the model file")
    loss = models.CharField(max_length=20, help_text="ce or denoise")
    file = models.FileField(upload_to="models/", max_length=500)
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.CANDIDATE)
    active = models.BooleanField(default=False, help_text="the model this project's precompute and one-click use")
    pinned = models.BooleanField(default=False, help_text="kept active by a manager whatever later runs score")
    oneclick_segmenter = models.CharField(
        max_length=20, default="geometric",
        help_text="what one-click uses with this model, chosen by the held-back scores: geometric, learned or hybrid")
    data = models.JSONField(default=dict, blank=True, help_text="the frames and folders it was trained on")
    settings = models.JSONField(default=dict, blank=True, help_text="its training settings (seed included)")
    scores = models.JSONField(default=dict, blank=True, help_text="its scores on the held-back frames")
    training_run = models.ForeignKey(TrainingRun, on_delete=models.SET_NULL, null=True, blank=True,
                                     related_name="models")
    created_at = models.DateTimeField(auto_now_add=True)
    activated_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]
        constraints = [
            models.UniqueConstraint(fields=["project", "version"], name="segmenter_model_version_once"),
            models.UniqueConstraint(fields=["project"], condition=Q(active=True), name="one_active_segmenter_model"),
        ]

    def __str__(self) -> str:
        return f"{self.loss}-{self.version[:12]} ({self.project})"
