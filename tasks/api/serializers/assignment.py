"""What the tool loads for an assignment (frames, settings, limits, proposals) and its submit and timing."""

from __future__ import annotations

from rest_framework import serializers

from tasks.actions.annotation import FEATURES, SETTING_RULES, TRACKERS
from tasks.api.errors import StrictBooleanField, StrictFieldsMixin, StrictFloatField
from tasks.api.serializers.fields import MethodField, MotionFrameField, seven
from tasks.api.serializers.images import FrameImageInfoSerializer


class FrameInfoSerializer(serializers.Serializer):
    index = serializers.IntegerField()
    frame_id = serializers.CharField()
    timestamp = serializers.FloatField(allow_null=True)
    point_count = serializers.IntegerField()
    payload_bytes = serializers.IntegerField()
    points_url = serializers.CharField()
    images = FrameImageInfoSerializer(many=True, help_text="the frame's camera images ([] when none)")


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
    motion_frame = MotionFrameField(help_text="where tracking, carries and interpolation relate the frames: world "
                                              "(every frame has an ego pose) or sensor (the scene has no poses: the "
                                              "ego's own motion shows as the objects' motion; the tool says so)")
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
    source = serializers.CharField(help_text="what made it: the platform's proposer, the tracker, an import, or the "
                                             "name of the project's model server (docs/model-server.md)")
    box = seven()


class TrackProposalFrameSerializer(serializers.Serializer):
    frame = serializers.IntegerField()
    box = seven()
    point_count = serializers.IntegerField()


class TrackProposalSerializer(serializers.Serializer):
    key = serializers.IntegerField(help_text="the track within the scene")
    class_name = serializers.CharField(allow_null=True)
    confidence = serializers.FloatField(help_text="0..1 from the track's evidence; the list sorts by it, lowest first")
    frames = TrackProposalFrameSerializer(many=True)
    decision = serializers.ChoiceField(choices=["accepted", "rejected"], allow_null=True,
                                       help_text="the worker's decision (the newest track_accept / track_reject / "
                                                 "track_reopen event); null while undecided")
    track_id = serializers.IntegerField(allow_null=True, help_text="the accepted boxes' track id; null otherwise")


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
