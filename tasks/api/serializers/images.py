"""Camera images over the API: what the tool learns of a frame's images, and the image click."""

from __future__ import annotations

from rest_framework import serializers

from tasks.api.errors import StrictCharField, StrictFieldsMixin, StrictFloatField, StrictIntegerField
from tasks.api.serializers.assists import OneClickResponseSerializer


class FrameImageInfoSerializer(serializers.Serializer):
    camera = serializers.CharField()
    width = serializers.IntegerField()
    height = serializers.IntegerField()
    projection = serializers.ListField(child=serializers.FloatField(), min_length=12, max_length=12,
                                       help_text="3x4 camera -> pixel projection, row-major")
    cam_from_lidar = serializers.ListField(child=serializers.FloatField(), min_length=16, max_length=16,
                                           help_text="4x4 LiDAR -> camera transform, row-major")
    url = serializers.CharField(help_text="the image (GET, same access as the points; ?width=N for a JPEG "
                                          "no wider than N)")


class ImageClickRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    camera = StrictCharField(max_length=64, help_text="the camera's name, as in the frame's images")
    pixel = serializers.ListField(child=StrictFloatField(), min_length=2, max_length=2,
                                  help_text="the clicked pixel [u, v] of the full-size image")
    track_id = StrictIntegerField(required=False, allow_null=True,
                                  help_text="the object's track, when it has one: the box gets the track's size")


class ImageClickResponseSerializer(OneClickResponseSerializer):
    click = serializers.ListField(child=serializers.FloatField(), min_length=3, max_length=3, allow_null=True,
                                  help_text="the 3D point [x, y, z] the pixel's ray chose, or null")


class SignedMediaSerializer(serializers.Serializer):
    """A stored file's signed URL (S3 storage, ``Accept: application/json`` first): fetch it with no
    credentials and no custom headers."""

    url = serializers.CharField(help_text="the file in the bucket, signed; GET it within expires_in seconds")
    expires_in = serializers.IntegerField(help_text="seconds the URL is good for (SANE_SIGNED_URL_SECONDS)")
    etag = serializers.CharField(help_text="the file's ETag")
    bytes = serializers.IntegerField(help_text="the file's size")
