"""A task's result: the QA verdict on its submissions and the consensus boxes a reviewer may fix."""

from __future__ import annotations

from django.db import models

from tasks.models.geometry import BoxGeometry
from tasks.models.scenes import Frame
from tasks.models.work import AnnotationTask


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
