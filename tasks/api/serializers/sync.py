"""The offline queue's batched writes: events and box ops in one request, answered op by op."""

from __future__ import annotations

from rest_framework import serializers

from tasks.actions.annotation import EDITABLE
from tasks.api.errors import StrictBooleanField, StrictCharField, StrictFieldsMixin, StrictIntegerField
from tasks.api.serializers.boxes import BoxStateSerializer
from tasks.api.serializers.fields import MAX_EVENTS, MAX_OPS, BoundedDictField, _uuid_or_blank, seven
from tasks.models import Box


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
