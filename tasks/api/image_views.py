"""Camera images of the annotation API: a frame's image (bytes, or a downscaled JPEG) and the image click.

Same access as the frame's points (``AssignmentAPIView``: the capability header or a staff login; a
frame outside the assignment's range is not found). The image click is one-click's assist: the
``oneclick`` feature and the ``oneclick`` rate.
"""

from __future__ import annotations

from django.http import HttpResponse, HttpResponseNotModified
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, extend_schema
from rest_framework.response import Response

from tasks.actions import annotation as act
from tasks.actions.images import CACHE_CONTROL, MAX_WIDTH, MIN_WIDTH, clean_width, image_content
from tasks.actions.media_urls import image_file_response
from tasks.api import serializers as s
from tasks.api.throttles import OneClickThrottle
from tasks.api.views import TAG, AssignmentAPIView, _errors

WIDTH_PARAM = OpenApiParameter("width", int, description=f"a JPEG no wider than this ({MIN_WIDTH}..{MAX_WIDTH} "
                                                         "pixels, aspect kept); without it the stored original")


def frame_image_response(request, row, width: int | None) -> HttpResponse:
    """The stored image itself (a signed URL with S3, else streamed: ``tasks.actions.media_urls``), or its
    downscaled JPEG, which Django serves from its cache whatever the storage."""
    if width is None:
        return image_file_response(request, row)
    return image_response(request, *image_content(row, width))


def image_response(request, blob: bytes, content_type: str, etag: str) -> HttpResponse:
    """The image answer (or 304 for the same ETag), privately cacheable."""
    if request.headers.get("If-None-Match") == etag:
        response = HttpResponseNotModified()
    else:
        response = HttpResponse(blob, content_type=content_type)
        response["Content-Length"] = str(len(blob))
        response["X-Content-Type-Options"] = "nosniff"
    response["ETag"] = etag
    response["Cache-Control"] = CACHE_CONTROL
    return response


class FrameImage(AssignmentAPIView):
    @extend_schema(tags=TAG, parameters=[WIDTH_PARAM],
                   summary="A camera image of the frame (PNG/JPEG as stored, or with ?width a downscaled JPEG)",
                   description="The stored image: streamed with local storage; with S3 a short-lived signed URL "
                               "(as the frame's points). A downscaled JPEG is always served from Django's cache.",
                   responses={(200, "image/png"): OpenApiTypes.BINARY, (200, "image/jpeg"): OpenApiTypes.BINARY,
                              (200, "application/json"): s.SignedMediaSerializer, **_errors(403, 404)})
    def get(self, request, pk, index, camera):
        assignment = self.assignment(pk)
        width = clean_width(request.query_params.get("width"))
        row = act.frame_image_for(assignment, index, camera)
        return frame_image_response(request, row, width)


class ImageClick(AssignmentAPIView):
    throttle_classes = [OneClickThrottle]

    @extend_schema(tags=TAG, request=s.ImageClickRequestSerializer,
                   responses={200: s.ImageClickResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="One-click from the camera image: the box of the object a clicked pixel shows")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        data = self.valid(s.ImageClickRequestSerializer, request.data)
        return Response(act.image_click_at(assignment, index, data["camera"], data["pixel"], data.get("track_id")))
