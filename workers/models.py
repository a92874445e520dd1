"""The crowd: who does the work. (Backends, qualifications and payments come with the crowd issue.)"""

from __future__ import annotations

from django.db import models


class Worker(models.Model):
    backend = models.CharField(max_length=40, default="builtin", help_text="crowd backend that knows this worker")
    external_id = models.CharField(max_length=200, help_text="the worker's id at that backend")
    display_name = models.CharField(max_length=200, blank=True)
    trust_score = models.FloatField(default=0.5, help_text="0..1, from gold results and agreement")
    blocked = models.BooleanField(default=False)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["backend", "external_id"]
        constraints = [models.UniqueConstraint(fields=["backend", "external_id"], name="worker_once_per_backend")]

    def __str__(self) -> str:
        return self.display_name or f"{self.backend}:{self.external_id}"
