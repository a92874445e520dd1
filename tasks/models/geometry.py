"""The seven numbers every kind of box stores, in one abstract base so all boxes read and write alike."""

from __future__ import annotations

import numpy as np
from django.db import models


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
