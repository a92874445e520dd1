"""A team's own detector, registered by a project manager: the model server the precompute asks
for every frame's boxes (docs/model-server.md; the client is ``sane.modelserver``)."""

from __future__ import annotations

from django.core.exceptions import ValidationError
from django.db import models

from tasks.models.scenes import Project


class ModelServer(models.Model):
    class Status(models.TextChoices):
        UNCHECKED = "unchecked", "not checked yet"
        UP = "up", "up"
        DOWN = "down", "down (no connection)"
        TIMEOUT = "timeout", "too slow (timed out)"
        ERROR = "error", "failing (server error)"
        REFUSED = "refused", "answer refused (broken or not allowed)"

    project = models.ForeignKey(Project, on_delete=models.CASCADE, related_name="model_servers")
    name = models.SlugField(max_length=40, help_text="the proposals' source (model name) in the tool, review and QA")
    url = models.URLField(max_length=500, help_text="the server's base URL: GET /health, POST /setup, POST /predict")
    token = models.CharField(max_length=500, blank=True,
                             help_text="sent as 'Authorization: Token ...'; never shown or logged")
    classes = models.JSONField(default=list, blank=True,
                               help_text="the classes it predicts (names of the project's ontology); empty: any "
                                         "class of the ontology")
    score_threshold = models.FloatField(default=0.0, help_text="boxes scoring below it are not stored")
    enabled = models.BooleanField(default=True, help_text="the precompute asks it (one enabled server per project)")
    timeout_seconds = models.FloatField(default=30.0, help_text="per call")
    retries = models.PositiveSmallIntegerField(default=2, help_text="further tries of a call that may pass")
    max_concurrent = models.PositiveSmallIntegerField(default=4, help_text="calls at once, per worker process")
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.UNCHECKED)
    status_message = models.TextField(blank=True)
    checked_at = models.DateTimeField(null=True, blank=True)
    server_model_version = models.CharField(
        max_length=60, blank=True,
        help_text="what its /setup answered (the check stores it); a new one is a new precompute version: "
                  "precompute the scenes again")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        verbose_name = "model server"
        ordering = ["project", "name"]
        constraints = [
            models.UniqueConstraint(fields=["project", "name"], name="model_server_name_once"),
            models.UniqueConstraint(fields=["project"], condition=models.Q(enabled=True),
                                    name="one_enabled_model_server"),
        ]

    def __str__(self) -> str:
        return f"{self.name} ({self.project})"

    def clean(self):
        errors = {}
        classes = self.classes or []
        if not isinstance(classes, list) or not all(isinstance(c, str) for c in classes):
            errors["classes"] = "a JSON list of class names"
        elif self.project_id:
            unknown = sorted(set(classes) - set(self.project.ontology or []))
            if unknown:
                errors["classes"] = f"not in the project's ontology: {', '.join(unknown)}"
        if not 0.0 <= float(self.score_threshold) <= 1.0:
            errors["score_threshold"] = "between 0 and 1"
        if not 0.1 <= float(self.timeout_seconds) <= 600:
            errors["timeout_seconds"] = "between 0.1 and 600 seconds"
        if self.max_concurrent < 1:
            errors["max_concurrent"] = "at least 1"
        if errors:
            raise ValidationError(errors)
