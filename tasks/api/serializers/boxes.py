"""An annotator's boxes as the API reads and writes them one at a time, and its error answers."""

from __future__ import annotations

from rest_framework import serializers

from tasks.api.errors import StrictBooleanField, StrictCharField, StrictFieldsMixin, StrictIntegerField
from tasks.api.serializers.fields import seven
from tasks.models import Box


class BoxStateSerializer(serializers.Serializer):
    uid = serializers.UUIDField()
    frame = serializers.IntegerField(help_text="frame index in the scene")
    track_id = serializers.IntegerField()
    class_name = serializers.CharField()
    source = serializers.ChoiceField(choices=Box.Source.choices)
    locked = serializers.BooleanField()
    deleted = serializers.BooleanField()
    interpolated = serializers.BooleanField(help_text="filled between two keyframes, not yet touched or confirmed")
    version = serializers.IntegerField(help_text="bumped by every accepted write")
    box = seven()
    created_at = serializers.DateTimeField(allow_null=True)
    updated_at = serializers.DateTimeField(allow_null=True)


class BoxCreateSerializer(StrictFieldsMixin, serializers.Serializer):
    uid = serializers.UUIDField(required=False, help_text="the client's id; resending the same create is harmless")
    frame = StrictIntegerField()
    track_id = StrictIntegerField(required=False, allow_null=True, help_text="omitted: a new track")
    class_name = StrictCharField(max_length=50)
    source = serializers.ChoiceField(choices=Box.Source.choices, default=Box.Source.MANUAL)
    locked = StrictBooleanField(default=False)
    interpolated = StrictBooleanField(default=False, help_text="filled between two keyframes (interpolate/)")
    box = seven()
    client_time = serializers.DateTimeField(required=False, allow_null=True)


class BoxUpdateSerializer(StrictFieldsMixin, serializers.Serializer):
    version = StrictIntegerField(help_text="the version this change is based on; a stale one gets 409")
    track_id = StrictIntegerField(required=False)
    class_name = StrictCharField(required=False, max_length=50)
    locked = StrictBooleanField(required=False)
    deleted = StrictBooleanField(required=False, help_text="false restores a deleted box (undo)")
    interpolated = StrictBooleanField(
        required=False, help_text="false confirms an interpolated box; omitted, any change clears the mark")
    box = seven(required=False)
    client_time = serializers.DateTimeField(required=False, allow_null=True)


class ErrorSerializer(serializers.Serializer):
    """Every error answer: one sentence, and for refused fields what each was refused for."""

    detail = serializers.CharField()
    errors = serializers.DictField(required=False, help_text="field name: its problems (400 of refused fields)")
    current = BoxStateSerializer(required=False, allow_null=True, help_text="what the server holds (409)")


class BoxListQuerySerializer(serializers.Serializer):  # a query: other parameters are ignored
    frame = serializers.IntegerField(required=False, allow_null=True)
    deleted = serializers.CharField(required=False, allow_blank=True, max_length=10)


class VersionQuerySerializer(serializers.Serializer):  # a query: other parameters are ignored
    version = serializers.IntegerField()
