"""The files the review page loads for a frame (staff only): its point payload and its camera images."""

from __future__ import annotations

from django.contrib.admin.views.decorators import staff_member_required
from django.core.files.storage import default_storage
from django.http import HttpResponse, JsonResponse
from django.shortcuts import get_object_or_404
from django.urls import reverse

from sane.errors import InputError
from tasks.actions.frames import ensure_payload
from tasks.actions.images import clean_width, find_image, image_content, image_list
from tasks.api.image_views import image_response
from tasks.models import Frame


def review_images(frame: Frame) -> list[dict]:
    """The frame's images for the review canvas, each ``url`` the staff-only image view."""
    return image_list(frame, lambda row: reverse("review:frame_image", args=[frame.pk, row.camera]))


@staff_member_required
def frame_points(request, pk: int):
    """The frame's compact point payload (gzip; the page decompresses it itself)."""
    frame = get_object_or_404(Frame, pk=pk)
    name = ensure_payload(frame)
    with default_storage.open(name, "rb") as fh:
        blob = fh.read()
    response = HttpResponse(blob, content_type="application/octet-stream")
    response["Cache-Control"] = "private, max-age=3600"
    return response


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
    return image_response(request, *image_content(row, width))
