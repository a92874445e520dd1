"""A frame's camera images: one stored PNG/JPEG per camera with the camera model that projects into it."""

from __future__ import annotations

from django.db import models

from sane.camera import Camera
from tasks.models.scenes import Frame

IMAGE_CONTENT_TYPES = (("image/png", "PNG"), ("image/jpeg", "JPEG"))


class FrameImage(models.Model):
    """Stored at import beside the frame's points (same storage, ``images/scene-<pk>/``); never edited.
    ``projection`` (3x4) and ``cam_from_lidar`` (4x4) are row-major, as ``sane.camera.Camera``."""

    frame = models.ForeignKey(Frame, on_delete=models.CASCADE, related_name="images")
    camera = models.CharField(max_length=64, help_text="the camera's name (image_2, CAM_FRONT, ...)")
    file = models.FileField(upload_to="images/", max_length=500)
    width = models.PositiveIntegerField()
    height = models.PositiveIntegerField()
    projection = models.JSONField(help_text="3x4 camera -> pixel projection, row-major (12 numbers)")
    cam_from_lidar = models.JSONField(help_text="4x4 LiDAR -> camera transform, row-major (16 numbers)")
    content_type = models.CharField(max_length=20, choices=IMAGE_CONTENT_TYPES)
    byte_size = models.PositiveIntegerField()

    class Meta:
        verbose_name = "frame image"
        verbose_name_plural = "frame images"
        ordering = ["frame", "camera"]
        constraints = [models.UniqueConstraint(fields=["frame", "camera"], name="frame_image_camera_unique")]

    def __str__(self) -> str:
        return f"{self.frame} {self.camera}"

    def camera_model(self) -> Camera:
        """The engine's camera (raises InputError when the stored numbers are malformed)."""
        return Camera(self.camera, self.projection, self.cam_from_lidar, self.width, self.height)
