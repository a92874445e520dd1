"""Request and response shapes of the annotation API (they also make the OpenAPI schema).

Boxes travel as the engine's seven numbers ``[x, y, z, l, w, h, yaw]`` (LiDAR frame, geometric
centre, yaw about +z from +x). Frames are named by their index in the scene. Deeper checks (class
in the ontology, frame in the assignment's range, sizes) happen in ``tasks.actions.annotation``.
"""

from __future__ import annotations

import json
import uuid

from drf_spectacular.utils import extend_schema_field
from rest_framework import serializers

from tasks.actions.annotation import (
    CARRY_REASONS,
    DIRECTIONS,
    EDITABLE,
    FEATURES,
    INTERPOLATION_METHODS,
    SETTING_RULES,
    TRACKERS,
)
from tasks.api.errors import (
    StrictBooleanField,
    StrictCharField,
    StrictFieldsMixin,
    StrictFloatField,
    StrictIntegerField,
)
from tasks.models import Box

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


class FrameInfoSerializer(serializers.Serializer):
    index = serializers.IntegerField()
    frame_id = serializers.CharField()
    timestamp = serializers.FloatField(allow_null=True)
    point_count = serializers.IntegerField()
    payload_bytes = serializers.IntegerField()
    points_url = serializers.CharField()


class SettingsSerializer(StrictFieldsMixin, serializers.Serializer):
    oneclick_radius = StrictFloatField(required=False, min_value=SETTING_RULES["oneclick_radius"][1],
                                             max_value=SETTING_RULES["oneclick_radius"][2])
    tracker = serializers.ChoiceField(choices=TRACKERS, required=False)
    point_size = StrictFloatField(required=False, min_value=SETTING_RULES["point_size"][1],
                                        max_value=SETTING_RULES["point_size"][2])
    color_mode = serializers.ChoiceField(choices=SETTING_RULES["color_mode"][1], required=False)
    show_proposals = StrictBooleanField(required=False)
    show_unlikely_proposals = StrictBooleanField(
        required=False,
        help_text="also show the proposals scoring below proposal_min_score (walls, bushes, far objects)")


class LimitsSerializer(serializers.Serializer):
    carry_max_steps = serializers.IntegerField(help_text="boxes x frames one carry/ may carry")
    carry_max_seconds = serializers.FloatField(help_text="a carry stops reading frames after this")
    track_size_max_boxes = serializers.IntegerField()
    track_max_boxes = serializers.IntegerField(help_text="boxes one track/ or carry/ may carry")


class AssignmentSerializer(serializers.Serializer):
    id = serializers.IntegerField()
    status = serializers.CharField()
    writable = serializers.BooleanField()
    scene = serializers.CharField()
    project = serializers.CharField()
    frame_start = serializers.IntegerField()
    frame_end = serializers.IntegerField()
    frames = FrameInfoSerializer(many=True)
    ontology = serializers.ListField(child=serializers.CharField())
    tool_config = serializers.CharField(help_text="as stored (legacy values such as 'all' are still read)")
    configuration = serializers.CharField(help_text="the tool configuration's name: baseline, oneclick, motion, "
                                                    "guided or full (sane.configurations)")
    features = serializers.ListField(child=serializers.ChoiceField(choices=FEATURES),
                                     help_text="what the configuration enables; the API refuses the rest with 403")
    trackers = serializers.ListField(child=MethodField(), help_text="trackers this assignment may use (copy always)")
    limits = LimitsSerializer(help_text="the bounds of one long request (carry/, interpolate/, track-size/)")
    proposal_min_score = serializers.FloatField(
        help_text="the tool hides proposals scoring below this (their share of points a learned model calls an object)")
    settings = SettingsSerializer()
    visited_frames = serializers.ListField(child=serializers.IntegerField())
    last_frame = serializers.IntegerField(allow_null=True)
    started_at = serializers.DateTimeField(allow_null=True)
    submitted_at = serializers.DateTimeField(allow_null=True)


class ProposalSerializer(serializers.Serializer):
    id = serializers.IntegerField()
    kind = serializers.CharField()
    class_name = serializers.CharField(allow_null=True)
    score = serializers.FloatField()
    point_count = serializers.IntegerField()
    track_key = serializers.IntegerField(allow_null=True)
    box = seven()


class OneClickRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    click = serializers.ListField(child=StrictFloatField(), min_length=3, max_length=3,
                                  help_text="the clicked point [x, y, z]")
    params = BoundedDictField(required=False, help_text="OneClickParams overrides (unknown names refused)")
    track_id = StrictIntegerField(required=False, allow_null=True,
                                  help_text="the object's track, when it has one: the box gets the track's size")


class OneClickResponseSerializer(serializers.Serializer):
    ok = serializers.BooleanField()
    reason = serializers.CharField(allow_blank=True)
    box = seven(allow_null=True)
    class_name = serializers.CharField(allow_null=True)
    point_count = serializers.IntegerField()
    context_cached = serializers.BooleanField(help_text="false when this click paid for the frame's context")
    ms = serializers.FloatField(help_text="server time of the call")
    diagnostics = serializers.DictField()
    track_size = serializers.ListField(child=serializers.FloatField(), min_length=3, max_length=3, allow_null=True,
                                       help_text="[l, w, h] of the named track given to the box, or null")


class BoxGeometryRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    box = seven()
    class_name = StrictCharField(required=False, allow_null=True, max_length=50)


class BoxGeometryResponseSerializer(serializers.Serializer):
    box = seven()


class TrackBoxSerializer(StrictFieldsMixin, serializers.Serializer):
    track_id = StrictIntegerField()
    box = seven()


@extend_schema_field({"type": "string", "enum": list(DIRECTIONS), "description": "forward (default) or backward"})
class DirectionField(serializers.ChoiceField):
    def __init__(self, **kwargs):
        super().__init__(choices=DIRECTIONS, **kwargs)


class TrackRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    method = MethodField(required=False, help_text="default: the annotator's setting")
    direction = DirectionField(required=False, help_text="forward: to the next frame (default); backward: to the "
                                                         "previous one")
    boxes = TrackBoxSerializer(many=True, help_text="boxes of this frame to carry to the next (previous) one")
    obstacles = serializers.ListField(child=seven(), required=False,
                                      help_text="boxes already final in the target frame (locked or edited)")


class TrackResponseSerializer(serializers.Serializer):
    to_frame = serializers.IntegerField()
    direction = serializers.CharField()
    method = serializers.CharField()
    boxes = TrackBoxSerializer(many=True)
    ms = serializers.FloatField()


class CarryRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    method = MethodField(required=False, help_text="default: the annotator's setting")
    direction = DirectionField(required=False, help_text="forward: to the task's last frame (default); backward: "
                                                         "to its first")
    boxes = TrackBoxSerializer(many=True, help_text="boxes of this frame to carry")
    max_frames = StrictIntegerField(required=False, min_value=1, max_value=100000,
                                    help_text="carry at most this many frames (default: to the end of the task)")


class CarryFrameSerializer(serializers.Serializer):
    frame = serializers.IntegerField()
    boxes = TrackBoxSerializer(many=True)


class CarryTrackSerializer(serializers.Serializer):
    track_id = serializers.IntegerField()
    carried = serializers.IntegerField(help_text="frames the track was carried to")
    last_frame = serializers.IntegerField(allow_null=True, help_text="the last frame it got a box on")
    stopped_at = serializers.IntegerField(allow_null=True, help_text="the frame where it stopped (null: the end)")
    reason = serializers.ChoiceField(choices=CARRY_REASONS, help_text=(
        "end: the task's frames ran out; left: too few points (the object left or is hidden); out_of_range: too far; "
        "unsure: the fit is not to be trusted; annotated: that frame has a box of this track already (kept); "
        "limit: this request's time ran out (carry again from last_frame)"))
    message = serializers.CharField()


class CarryResponseSerializer(serializers.Serializer):
    from_frame = serializers.IntegerField()
    direction = serializers.CharField()
    method = serializers.CharField()
    frames = CarryFrameSerializer(many=True, help_text="in carry order; only frames that got a box")
    tracks = CarryTrackSerializer(many=True)
    ms = serializers.FloatField()


class InterpolateRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    """Keyframe a is this frame (``box``), keyframe b is ``to_frame`` (``to_box``), before or after it."""

    track_id = StrictIntegerField()
    to_frame = StrictIntegerField(help_text="the other keyframe (before or after this one)")
    box = seven()  # the track's box on this frame (keyframe a)
    to_box = seven()  # the track's box on to_frame (keyframe b)
    method = serializers.ChoiceField(choices=INTERPOLATION_METHODS, required=False, help_text=(
        "motion: the motion model's path alone; guided: refined by the search on each frame's points "
        "(default: the best the configuration allows)"))


class FrameBoxSerializer(serializers.Serializer):
    frame = serializers.IntegerField()
    box = seven()


class InterpolateResponseSerializer(serializers.Serializer):
    track_id = serializers.IntegerField()
    from_frame = serializers.IntegerField()
    to_frame = serializers.IntegerField()
    method = serializers.CharField()
    size = serializers.ListField(child=serializers.FloatField(), min_length=3, max_length=3)
    boxes = FrameBoxSerializer(many=True, help_text="the frames strictly between the keyframes, by rising index")
    ms = serializers.FloatField()


class FrameBoxInputSerializer(StrictFieldsMixin, serializers.Serializer):
    frame = StrictIntegerField()
    box = seven()


class TrackSizeRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    boxes = FrameBoxInputSerializer(many=True, max_length=1000, help_text="the track's boxes, one per frame")
    best = StrictIntegerField(required=False, min_value=1, max_value=20,
                              help_text="the size is the median over this many best-seen frames (default 3)")


class SizedBoxSerializer(serializers.Serializer):
    frame = serializers.IntegerField()
    box = seven()
    points = serializers.IntegerField(help_text="points inside the box as given")


class TrackSizeResponseSerializer(serializers.Serializer):
    size = serializers.ListField(child=serializers.FloatField(), min_length=3, max_length=3)
    boxes = SizedBoxSerializer(many=True, help_text="each box with the track's size, its bottom kept")
    ms = serializers.FloatField()


class EventSerializer(StrictFieldsMixin, serializers.Serializer):
    uid = StrictCharField(max_length=64, required=False, allow_blank=True,
                          help_text="the client's id; a resent event is stored once")
    kind = StrictCharField(max_length=40)
    frame = StrictIntegerField(required=False, allow_null=True)
    box = StrictCharField(required=False, allow_null=True, allow_blank=True, max_length=36,
                          validators=[_uuid_or_blank], help_text="box uid")
    data = BoundedDictField(required=False)
    client_time = serializers.DateTimeField(required=False, allow_null=True)


class EventBatchSerializer(StrictFieldsMixin, serializers.Serializer):
    events = EventSerializer(many=True, max_length=MAX_EVENTS)


class SyncStateSerializer(StrictFieldsMixin, serializers.Serializer):
    """A queued write's box state: create needs frame, class_name and box; update takes any of
    the editable ones (frame and source are ignored there)."""

    frame = StrictIntegerField(required=False)
    track_id = StrictIntegerField(required=False, allow_null=True)
    class_name = StrictCharField(required=False, max_length=50)
    source = serializers.ChoiceField(choices=Box.Source.choices, required=False)
    locked = StrictBooleanField(required=False)
    deleted = StrictBooleanField(required=False)
    interpolated = StrictBooleanField(required=False)
    box = seven(required=False)


class SyncOpSerializer(StrictFieldsMixin, serializers.Serializer):
    id = StrictCharField(max_length=64, help_text="the client's id of the queued write")
    op = serializers.ChoiceField(choices=["create", "update"])
    uid = serializers.UUIDField()
    base = StrictIntegerField(required=False, allow_null=True, help_text="update: the version it is based on")
    state = SyncStateSerializer(help_text=f"create: frame, track_id, class_name, source, locked, box; "
                                          f"update: any of {', '.join(EDITABLE)}")
    client_time = serializers.DateTimeField(required=False, allow_null=True)

    def validate(self, attrs):
        if attrs["op"] == "create":
            missing = [k for k in ("frame", "class_name", "box") if k not in attrs["state"]]
            if missing:
                raise serializers.ValidationError({"state": [f"a create needs {', '.join(missing)}"]})
        return attrs


class SyncRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    """The schema of a sync body; each op and event is checked on its own (a bad one is answered
    in ``results`` / ``events_refused``, the others are stored)."""

    ops = SyncOpSerializer(many=True, max_length=MAX_OPS, required=False)
    events = EventSerializer(many=True, max_length=MAX_EVENTS, required=False)


class SyncEnvelopeSerializer(StrictFieldsMixin, serializers.Serializer):
    """What the sync view parses first: the two lists, their items unchecked."""

    ops = serializers.ListField(child=serializers.JSONField(), max_length=MAX_OPS, required=False)
    events = serializers.ListField(child=serializers.JSONField(), max_length=MAX_EVENTS, required=False)


class RefusedEventSerializer(serializers.Serializer):
    index = serializers.IntegerField(help_text="its place in the request's events")
    uid = serializers.CharField(allow_null=True)
    status = serializers.IntegerField()
    detail = serializers.CharField()


class SyncResultSerializer(serializers.Serializer):
    id = serializers.CharField(allow_null=True)
    uid = serializers.UUIDField(allow_null=True)
    status = serializers.IntegerField()
    box = BoxStateSerializer(required=False)
    detail = serializers.CharField(required=False)
    current = BoxStateSerializer(required=False, allow_null=True)


class SyncResponseSerializer(serializers.Serializer):
    results = SyncResultSerializer(many=True)
    events_stored = serializers.IntegerField()
    events_refused = RefusedEventSerializer(many=True, help_text="events refused (the browser drops them)")


class EventsResponseSerializer(serializers.Serializer):
    stored = serializers.IntegerField()


class BoxListQuerySerializer(serializers.Serializer):  # a query: other parameters are ignored
    frame = serializers.IntegerField(required=False, allow_null=True)
    deleted = serializers.CharField(required=False, allow_blank=True, max_length=10)


class VersionQuerySerializer(serializers.Serializer):  # a query: other parameters are ignored
    version = serializers.IntegerField()


class SubmitResponseSerializer(serializers.Serializer):
    status = serializers.CharField()
    submitted_at = serializers.DateTimeField()
    active_seconds = serializers.FloatField()
    boxes = serializers.IntegerField()
    crowd = serializers.DictField(help_text="what the crowd backend answers (e.g. a completion code)")


class TimingSerializer(serializers.Serializer):
    active_seconds = serializers.FloatField()
    objects = serializers.IntegerField()
    seconds_per_object = serializers.FloatField(allow_null=True)
    mean_edit_seconds = serializers.FloatField(allow_null=True)
    per_box = serializers.DictField(child=serializers.FloatField())
    idle_after_s = serializers.FloatField()
