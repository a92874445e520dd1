"""The files the review page loads for a frame (staff only): its point payload and its camera images."""

from __future__ import annotations

from django.contrib.admin.views.decorators import staff_member_required
from django.http import JsonResponse
from django.shortcuts import get_object_or_404
from django.urls import reverse

from sane.errors import InputError
from tasks.actions.images import clean_width, find_image, image_list
from tasks.actions.media_urls import payload_response
from tasks.api.image_views import frame_image_response
from tasks.models import Frame


def review_images(frame: Frame) -> list[dict]:
    """The frame's images for the review canvas, each ``url`` the staff-only image view."""
    return image_list(frame, lambda row: reverse("review:frame_image", args=[frame.pk, row.camera]))


@staff_member_required
def frame_points(request, pk: int):
    """The frame's compact point payload (gzip; the page decompresses it itself): streamed, or with S3 a
    signed URL of the bucket (``tasks.actions.media_urls``)."""
    return payload_response(request, get_object_or_404(Frame, pk=pk), max_age=3600)


@staff_member_required
def frame_image(request, pk: int, camera: str):
    """A camera image of the frame, as ``tasks:api-frame-image`` serves it (``?width=N`` too)."""
    frame = get_object_or_404(Frame, pk=pk)
    try:
        width = clean_width(request.GET.get("width"))
    except InputError as exc:
        return JsonResponse({"detail": exc.reason}, status=400)
    row = find_image(frame, camera)
    if row is None:
        return JsonResponse({"detail": f"frame {frame.index} has no image of camera {camera!r}"}, status=404)
    return frame_image_response(request, row, width)
