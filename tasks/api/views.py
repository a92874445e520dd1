"""Endpoints of the annotation tool. Thin: access check, shape check, one action call.

Every view works on one assignment (``/api/assignments/<pk>/...``) reached by its capability link or
by a staff login (``tasks.api.permissions``). Reference boxes, DontCare regions and gold-frame
choices are never part of any answer.
"""

from __future__ import annotations

import uuid

from django.conf import settings
from django.core.exceptions import RequestDataTooBig
from django.urls import reverse
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, extend_schema
from rest_framework import status
from rest_framework.authentication import SessionAuthentication
from rest_framework.response import Response
from rest_framework.views import APIView

from sane.errors import InputError
from tasks.actions import annotation as act
from tasks.actions import precompute
from tasks.actions.images import image_list
from tasks.actions.media_urls import payload_response
from tasks.api import serializers as s
from tasks.api.errors import PayloadTooLarge, StrictJSONParser, flat_detail
from tasks.api.permissions import AssignmentAccess, CapabilityAuthentication, assignment_for, is_worker_request
from tasks.api.throttles import CarryThrottle, OneClickThrottle, SyncThrottle, TrackThrottle
from tasks.configurations import configuration_name

TAG = ["annotation"]
ERRORS = {code: s.ErrorSerializer for code in (400, 401, 403, 404, 409, 413, 429)}


def _errors(*codes):
    """The error answers of an operation (every one ``ErrorSerializer``); any request may get a 400
    (a bad query or body), a 401 (a malformed capability), a 404 (a bad link) and a 429 (too many
    requests)."""
    return {c: ERRORS[c] for c in sorted({*codes, 400, 401, 404, 429})}


class AssignmentAPIView(APIView):
    authentication_classes = [CapabilityAuthentication, SessionAuthentication]
    permission_classes = [AssignmentAccess]
    parser_classes = [StrictJSONParser]

    def assignment(self, pk):
        return assignment_for(self.request, pk)

    def handle_exception(self, exc):
        if isinstance(exc, act.AnnotationError):
            body = {**exc.extra, "detail": exc.message}
            return Response(body, status=exc.status)
        if isinstance(exc, InputError):
            return Response({"detail": exc.reason}, status=status.HTTP_400_BAD_REQUEST)
        if isinstance(exc, RequestDataTooBig):  # the body was read before the parser saw it
            exc = PayloadTooLarge(f"the request body is larger than {settings.DATA_UPLOAD_MAX_MEMORY_SIZE} bytes")
        return super().handle_exception(exc)

    @staticmethod
    def valid(serializer_class, data):
        ser = serializer_class(data=data)
        ser.is_valid(raise_exception=True)
        return ser.validated_data


def _image_url(assignment, frame):
    return lambda row: reverse("tasks:api-frame-image", args=[assignment.pk, frame.index, row.camera])


def assignment_payload(request, assignment) -> dict:
    frames = act.assignment_frames(assignment).prefetch_related("images")
    return {
        "id": assignment.pk,
        "status": assignment.status,
        "writable": act.is_open(assignment),
        "scene": assignment.task.scene.name,
        "project": assignment.task.scene.project.name,
        "motion_frame": act.scene_frame(assignment.task.scene),
        "frame_start": assignment.task.frame_start,
        "frame_end": assignment.task.frame_end,
        "frames": [{"index": f.index, "frame_id": f.frame_id, "timestamp": f.timestamp, "point_count": f.point_count,
                    "payload_bytes": f.payload_bytes,
                    "points_url": reverse("tasks:api-frame-points", args=[assignment.pk, f.index]),
                    "images": image_list(f, _image_url(assignment, f))} for f in frames],
        "ontology": list(assignment.task.scene.project.ontology or []),
        "tool_config": assignment.tool_config,
        "configuration": configuration_name(assignment.tool_config),
        "features": act.tool_features(assignment),
        "trackers": act.tool_trackers(assignment),
        "limits": act.carry_limits(),
        "proposal_min_score": precompute.min_shown_score(assignment.task.scene.project),
        "settings": act.tool_settings(assignment),
        "visited_frames": list(assignment.visited_frames or []),
        "last_frame": assignment.last_frame,
        "started_at": assignment.started_at,
        "submitted_at": assignment.submitted_at,
    }


class AssignmentDetail(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.AssignmentSerializer, **_errors(403, 404)},
                   summary="The assignment: its frames, classes, enabled tools and the annotator's settings")
    def get(self, request, pk):
        assignment = self.assignment(pk)
        if is_worker_request(request) or assignment.user_id == request.user.pk:
            act.open_assignment(assignment)  # the annotator started; staff looking in does not start it
        return Response(assignment_payload(request, assignment))


class FramePoints(AssignmentAPIView):
    @extend_schema(tags=TAG, summary="The frame's points: the compact binary payload (gzip, see sane.payload)",
                   description="Local storage streams the bytes. With S3 the answer is a short-lived signed URL "
                               "of the bucket: 307 to it, or with `Accept: application/json` first "
                               '`{"url", "expires_in", "etag", "bytes"}` (tasks.actions.media_urls).',
                   responses={(200, "application/octet-stream"): OpenApiTypes.BINARY,
                              (200, "application/json"): s.SignedMediaSerializer, **_errors(403, 404)})
    def get(self, request, pk, index):
        assignment = self.assignment(pk)
        frame = act.frame_in_range(assignment, index)
        # the stored gzip bytes as they are: the browser inflates them with DecompressionStream
        response = payload_response(request, frame, max_age=86400)
        act.warm_frame(assignment, frame)  # its one-click context, loaded while the worker looks
        return response


class FrameProposals(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.ProposalSerializer(many=True), **_errors(403, 404)},
                   summary="Precomputed box proposals of the frame (automatic and tracked)")
    def get(self, request, pk, index):
        return Response(act.frame_proposals(self.assignment(pk), index))


class TrackProposals(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.TrackProposalSerializer(many=True), **_errors(403, 404)},
                   summary="The task's whole-track pre-labels (the auto tool), doubtful first")
    def get(self, request, pk):
        assignment = self.assignment(pk)
        shown = act.track_proposals(assignment, precompute.min_shown_score(assignment.task.scene.project))
        return Response(act.with_decisions(assignment, shown))


class OneClick(AssignmentAPIView):
    throttle_classes = [OneClickThrottle]

    @extend_schema(tags=TAG, request=s.OneClickRequestSerializer,
                   responses={200: s.OneClickResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="One-click annotation: the box of the object under a clicked point")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        data = self.valid(s.OneClickRequestSerializer, request.data)
        return Response(act.one_click_at(assignment, index, data["click"], data.get("params"), data.get("track_id")))


class Refit(AssignmentAPIView):
    throttle_classes = [OneClickThrottle]

    @extend_schema(tags=TAG, request=s.BoxGeometryRequestSerializer,
                   responses={200: s.RefitResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Re-fit a box to the points it holds, kept only where it fits them better")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        data = self.valid(s.BoxGeometryRequestSerializer, request.data)
        return Response(act.refit_box(assignment, index, data["box"], data.get("class_name")))


class EstimateHeight(AssignmentAPIView):
    throttle_classes = [OneClickThrottle]

    @extend_schema(tags=TAG, request=s.BoxGeometryRequestSerializer,
                   responses={200: s.BoxGeometryResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Set a box's bottom on the ground and its top at the highest point over it")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        data = self.valid(s.BoxGeometryRequestSerializer, request.data)
        return Response({"box": act.estimate_box_height(assignment, index, data["box"])})


def _refuse_oversized(raw, obstacles: bool = False) -> None:
    """Too many boxes (or obstacles) are refused on their count, before the serializer checks
    each one: a 2000-box request costs the server next to nothing."""
    if isinstance(raw, dict):
        boxes, obst = raw.get("boxes"), raw.get("obstacles") if obstacles else None
        act.check_track_size(boxes if isinstance(boxes, list) else None, obst if isinstance(obst, list) else None)


class Track(AssignmentAPIView):
    throttle_classes = [TrackThrottle]

    @extend_schema(tags=TAG, request=s.TrackRequestSerializer,
                   responses={200: s.TrackResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Carry boxes of this frame to the next (or previous) one (copy, motion model or guided)")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        _refuse_oversized(request.data, obstacles=True)
        data = self.valid(s.TrackRequestSerializer, request.data)
        return Response(act.track_to_next(assignment, index, [dict(b) for b in data["boxes"]], data.get("method"),
                                          data.get("obstacles"), data.get("direction")))


class Carry(AssignmentAPIView):
    throttle_classes = [CarryThrottle]

    @extend_schema(tags=TAG, request=s.CarryRequestSerializer,
                   responses={200: s.CarryResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Carry boxes of this frame frame by frame to the end (or start) of the task; says where "
                           "and why each track stopped")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        _refuse_oversized(request.data)
        data = self.valid(s.CarryRequestSerializer, request.data)
        return Response(act.carry_to_task_end(assignment, index, [dict(b) for b in data["boxes"]], data.get("method"),
                                              data.get("direction"), data.get("max_frames")))


class Interpolate(AssignmentAPIView):
    throttle_classes = [CarryThrottle]

    @extend_schema(tags=TAG, request=s.InterpolateRequestSerializer,
                   responses={200: s.InterpolateResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Fill the frames between two keyframes of a track (this frame and to_frame)")
    def post(self, request, pk, index):
        assignment = self.assignment(pk)
        data = self.valid(s.InterpolateRequestSerializer, request.data)
        return Response(act.interpolate_track(assignment, index, data["to_frame"], data["track_id"], data["box"],
                                              data["to_box"], data.get("method")))


class TrackSize(AssignmentAPIView):
    throttle_classes = [CarryThrottle]

    @extend_schema(tags=TAG, request=s.TrackSizeRequestSerializer,
                   responses={200: s.TrackSizeResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="One size for a track from its best-seen frames (the most points inside, then the nearest)")
    def post(self, request, pk):
        assignment = self.assignment(pk)
        data = self.valid(s.TrackSizeRequestSerializer, request.data)
        return Response(act.track_size_of(assignment, [dict(b) for b in data["boxes"]], data.get("best")))


FRAME_PARAM = OpenApiParameter("frame", int, description="only this frame (scene index)")
DELETED_PARAM = OpenApiParameter("deleted", bool, description="include deleted boxes")


class BoxList(AssignmentAPIView):
    @extend_schema(tags=TAG, parameters=[FRAME_PARAM, DELETED_PARAM],
                   responses={200: s.BoxStateSerializer(many=True), **_errors(403, 404)},
                   summary="The assignment's boxes")
    def get(self, request, pk):
        assignment = self.assignment(pk)
        query = self.valid(s.BoxListQuerySerializer, {k: v for k, v in request.query_params.items() if v != ""})
        deleted = query.get("deleted", "").lower() in ("1", "true", "yes")
        return Response(act.list_boxes(assignment, query.get("frame"), deleted))

    @extend_schema(tags=TAG, request=s.BoxCreateSerializer,
                   responses={201: s.BoxStateSerializer, 200: s.BoxStateSerializer, **_errors(400, 403, 413, 404, 409)},
                   summary="Create a box (200 when the same create was already stored)")
    def post(self, request, pk):
        assignment = self.assignment(pk)
        data = self.valid(s.BoxCreateSerializer, request.data)
        state, created = act.create_box(assignment, frame=data["frame"], box=data["box"], class_name=data["class_name"],
                                        source=data["source"], track_id=data.get("track_id"), locked=data["locked"],
                                        uid=data.get("uid"), client_time=data.get("client_time"),
                                        interpolated=data["interpolated"])
        return Response(state, status=status.HTTP_201_CREATED if created else status.HTTP_200_OK)


VERSION_PARAM = OpenApiParameter("version", int, required=True, description="the version the deletion is based on")


class BoxDetail(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.BoxStateSerializer, **_errors(403, 404)}, summary="One box")
    def get(self, request, pk, uid):
        return Response(act.get_box(self.assignment(pk), uid))

    @extend_schema(tags=TAG, request=s.BoxUpdateSerializer,
                   responses={200: s.BoxStateSerializer, **_errors(400, 403, 413, 404, 409)},
                   summary="Change a box; a change based on an old version is refused with 409")
    def patch(self, request, pk, uid):
        assignment = self.assignment(pk)
        data = dict(self.valid(s.BoxUpdateSerializer, request.data))
        version, client_time = data.pop("version"), data.pop("client_time", None)
        return Response(act.update_box(assignment, uid, version, data, client_time))

    @extend_schema(tags=TAG, parameters=[VERSION_PARAM],
                   responses={200: s.BoxStateSerializer, **_errors(400, 403, 413, 404, 409)},
                   summary="Delete a box (kept as deleted, so undo can restore it)")
    def delete(self, request, pk, uid):
        assignment = self.assignment(pk)
        query = self.valid(s.VersionQuerySerializer, request.query_params.dict())
        return Response(act.delete_box(assignment, uid, query["version"]))


class Sync(AssignmentAPIView):
    throttle_classes = [SyncThrottle]

    @extend_schema(tags=TAG, request=s.SyncRequestSerializer,
                   responses={200: s.SyncResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="The tool's queued box writes and events, applied in order (one result per write)")
    def post(self, request, pk):
        assignment = self.assignment(pk)
        data = self.valid(s.SyncEnvelopeSerializer, request.data)
        ops = [_sync_op(op) for op in data.get("ops", [])]
        events, refused, indices = [], [], []
        for i, raw in enumerate(data.get("events", [])):
            ser = s.EventSerializer(data=raw)
            if ser.is_valid():
                events.append(dict(ser.validated_data))
                indices.append(i)
            else:
                uid = raw.get("uid") if isinstance(raw, dict) and isinstance(raw.get("uid"), str) else None
                refused.append({"index": i, "uid": uid, "status": 400, "detail": flat_detail(ser.errors)})
        result = act.apply_batch(assignment, ops, events)
        result["events_refused"] = sorted(
            refused + [{**r, "index": indices[r["index"]]} for r in result["events_refused"]],
            key=lambda r: r["index"])
        return Response(result)


def _sync_op(raw) -> dict:
    """A queued write, checked on its own: a bad one becomes ``{"id", "uid", "invalid": why}``."""
    ser = s.SyncOpSerializer(data=raw)
    if ser.is_valid():
        op = dict(ser.validated_data)
        return {**op, "uid": str(op["uid"]), "state": dict(op["state"])}
    raw = raw if isinstance(raw, dict) else {}
    key = raw.get("id") if isinstance(raw.get("id"), str) else None
    try:
        uid = str(uuid.UUID(raw.get("uid"))) if isinstance(raw.get("uid"), str) else None
    except ValueError:
        uid = None
    return {"id": key, "uid": uid, "invalid": flat_detail(ser.errors)}


class Events(AssignmentAPIView):
    @extend_schema(tags=TAG, request=s.EventBatchSerializer,
                   responses={200: s.EventsResponseSerializer, **_errors(400, 403, 413, 404)},
                   summary="Record a batch of the tool's events (frame views, activity, focus...)")
    def post(self, request, pk):
        assignment = self.assignment(pk)
        data = self.valid(s.EventBatchSerializer, request.data)
        return Response({"stored": act.record_events(assignment, [dict(e) for e in data["events"]])})


class Settings(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.SettingsSerializer, **_errors(403, 404)},
                   summary="The annotator's tool settings (kept per worker)")
    def get(self, request, pk):
        return Response(act.tool_settings(self.assignment(pk)))

    @extend_schema(tags=TAG, request=s.SettingsSerializer,
                   responses={200: s.SettingsSerializer, **_errors(400, 403, 413)},
                   summary="Change some of the annotator's tool settings")
    def patch(self, request, pk):
        assignment = self.assignment(pk)
        return Response(act.save_tool_settings(assignment, self.valid(s.SettingsSerializer, request.data)))

    @extend_schema(tags=TAG, request=s.SettingsSerializer,
                   responses={200: s.SettingsSerializer, **_errors(400, 403, 413)},
                   summary="Change some of the annotator's tool settings (same as PATCH)")
    def put(self, request, pk):
        return self.patch(request, pk)


class Submit(AssignmentAPIView):
    @extend_schema(tags=TAG, request=None, responses={200: s.SubmitResponseSerializer, **_errors(400, 403, 409)},
                   summary="Submit: every frame must have been visited; ends the assignment")
    def post(self, request, pk):
        return Response(act.submit(self.assignment(pk)))


class Timing(AssignmentAPIView):
    @extend_schema(tags=TAG, responses={200: s.TimingSerializer, **_errors(403, 404)},
                   summary="Active time and time per object, computed from the events (idle time excluded)")
    def get(self, request, pk):
        return Response(act.timing_summary(self.assignment(pk)))
