"""The API's own field types and request-size limits, shared by every request and response shape."""

from __future__ import annotations

import json
import uuid

from drf_spectacular.utils import extend_schema_field
from rest_framework import serializers

from tasks.actions.annotation import DIRECTIONS, TRACKERS
from tasks.api.errors import StrictFloatField

MAX_EVENTS = 1000  # events per request (the browser sends at most 300)
MAX_OPS = 500  # box writes per sync request (the browser sends at most 100)
MAX_DATA_KEYS = 50  # keys of an event's data
MAX_DATA_BYTES = 4096  # an event's data, as JSON


@extend_schema_field({"type": "string", "description": "copy, motion or guided (as the tracker setting)"})
class MethodField(serializers.ChoiceField):
    """The tracker of a track request. Named once in the schema (as the setting's TrackerEnum):
    the same choices under a second name would make a second enum."""

    def __init__(self, **kwargs):
        super().__init__(choices=TRACKERS, **kwargs)


@extend_schema_field({"type": "string", "enum": list(DIRECTIONS), "description": "forward (default) or backward"})
class DirectionField(serializers.ChoiceField):
    def __init__(self, **kwargs):
        super().__init__(choices=DIRECTIONS, **kwargs)


MOTION_FRAMES = ("world", "sensor")
MOTION_FRAME_HELP = ("the frame the boxes of different frames are related in: world (every frame of the scene has an "
                     "ego pose: the ego's motion is taken out) or sensor (the scene has no poses: the ego's own motion "
                     "shows as the objects' motion)")


class MotionFrameField(serializers.ChoiceField):
    """Where an answer worked, world or sensor: one enum in the schema, ``MotionFrameEnum``
    (``ENUM_NAME_OVERRIDES``), whatever the fields that carry it are called."""

    def __init__(self, **kwargs):
        kwargs.setdefault("help_text", MOTION_FRAME_HELP)
        super().__init__(choices=MOTION_FRAMES, **kwargs)


class NullableMotionFrameField(MotionFrameField):
    def __init__(self, **kwargs):
        super().__init__(allow_null=True, **kwargs)


def _uuid_or_blank(value):
    if value:
        try:
            uuid.UUID(str(value))
        except ValueError:
            raise serializers.ValidationError("must be a box uid (a UUID)") from None


class BoundedDictField(serializers.DictField):
    """A JSON object of at most MAX_DATA_KEYS keys and MAX_DATA_BYTES bytes."""

    def to_internal_value(self, data):
        value = super().to_internal_value(data)
        if len(value) > MAX_DATA_KEYS:
            raise serializers.ValidationError(f"at most {MAX_DATA_KEYS} keys")
        if len(json.dumps(value)) > MAX_DATA_BYTES:
            raise serializers.ValidationError(f"at most {MAX_DATA_BYTES} bytes as JSON")
        return value


def seven(**kwargs) -> serializers.ListField:
    """A box: [x, y, z, length, width, height, yaw] (metres, radians, LiDAR frame)."""
    return serializers.ListField(child=StrictFloatField(), min_length=7, max_length=7,
                                 help_text="[x, y, z, length, width, height, yaw] in metres and radians, LiDAR frame",
                                 **kwargs)
