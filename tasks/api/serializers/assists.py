"""The engine's assists over the API: one-click, box fits, track, carry, interpolate and track size."""

from __future__ import annotations

from rest_framework import serializers

from tasks.actions.annotation import CARRY_REASONS, INTERPOLATION_METHODS
from tasks.api.errors import StrictCharField, StrictFieldsMixin, StrictFloatField, StrictIntegerField
from tasks.api.serializers.fields import (
    BoundedDictField,
    DirectionField,
    MethodField,
    MotionFrameField,
    NullableMotionFrameField,
    seven,
)


class OneClickRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    click = serializers.ListField(child=StrictFloatField(), min_length=3, max_length=3,
                                  help_text="the clicked point [x, y, z]")
    params = BoundedDictField(required=False, help_text="OneClickParams overrides (unknown names refused)")
    track_id = StrictIntegerField(required=False, allow_null=True,
                                  help_text="the object's track, when it has one: the box gets the track's "
                                            "size and front")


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
    track_front = serializers.ChoiceField(choices=["turned", "kept"], allow_null=True,
                                          help_text="whether the box was turned by 180 degrees to face the way "
                                                    "the named track's other boxes face (in the world frame, or "
                                                    "the sensor frame without poses: see frame), or null when no "
                                                    "track with other boxes is named")
    frame = NullableMotionFrameField()


class BoxGeometryRequestSerializer(StrictFieldsMixin, serializers.Serializer):
    box = seven()
    class_name = StrictCharField(required=False, allow_null=True, max_length=50)


class BoxGeometryResponseSerializer(serializers.Serializer):
    box = seven()


class RefitPointsSerializer(serializers.Serializer):
    total = serializers.IntegerField(help_text="the object's points: within 0.3 m of either box, above the ground")
    original = serializers.IntegerField(help_text="how many of them the box as it was holds")
    refit = serializers.IntegerField(help_text="how many of them the re-fitted box holds")


class RefitResponseSerializer(serializers.Serializer):
    box = seven()  # the better fit of the object's points: the re-fit or the box as it was
    kept = serializers.ChoiceField(choices=["refit", "original"],
                                   help_text="which one: the re-fit only when it holds more of the object's points, "
                                             "or as many in a box at least 10 % smaller")
    reason = serializers.CharField(help_text="why, in a sentence a worker can read")
    refit = seven()  # the re-fitted box, kept or not
    points = RefitPointsSerializer()


class TrackBoxSerializer(StrictFieldsMixin, serializers.Serializer):
    track_id = StrictIntegerField()
    box = seven()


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
    frame = MotionFrameField()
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
    frame = MotionFrameField()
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
    frame = MotionFrameField()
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
    frame = MotionFrameField()
    boxes = SizedBoxSerializer(many=True, help_text="each box with the track's size, its bottom kept")
    ms = serializers.FloatField()
