"""The auto tool's track proposals through the API: the task's whole tracks grouped and doubtful first, only
the task's frames, refused without the ``tracks`` feature (and so are boxes with source ``track``), and the
worker's decisions (track_accept / track_reject / track_reopen events) answered with them."""

from __future__ import annotations

import uuid

import pytest
from django.core.management import call_command
from django.utils import timezone

from tasks.models import AnnotationEvent, Box, Proposal, Scene
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, make_assignment, worker_client

pytestmark = pytest.mark.django_db

VERSION = "test-tracks-v1"


@pytest.fixture
def scene(media_dir):  # noqa: F811
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "5", verbosity=0)
    return Scene.objects.get()


def _track(scene, key, class_name, score, frames, x0=10.0, version=VERSION):
    for i in frames:
        frame = scene.frames.get(index=i)
        box = [x0 + i, 3.0 * key, -1.0, 4.0, 1.8, 1.5, 0.1]
        Proposal.objects.create(frame=frame, kind=Proposal.Kind.TRACK, ordinal=100 + key, track_key=key,
                                class_name=class_name, score=score, point_count=50 + i, model_name="autolabel",
                                model_version=version, **dict(zip(Proposal.GEOMETRY_FIELDS, box, strict=True)))


def _tracks(scene):
    # an older run's proposals, stored first: only the newest run is answered
    _track(scene, 5, "Car", 0.1, [0], version="old")
    _track(scene, 1, "Car", 0.9, [0, 1, 2, 3, 4])
    _track(scene, 2, "Pedestrian", 0.2, [1, 2])
    _track(scene, 3, "Bus", 0.5, [3, 4])  # a class the project's ontology lacks
    _track(scene, 4, "Car", 0.7, [4])  # outside the task's frames 0-3 below


def test_track_proposals_need_the_tracks_feature(scene):
    _tracks(scene)
    full = make_assignment(scene, end=3, worker="w-full", tool_config="full")
    res = worker_client(full).get(api(full, "track-proposals/"))
    assert res.status_code == 403 and "Track proposals" in res.json()["detail"] and "'full'" in res.json()["detail"]
    auto = make_assignment(scene, end=3, worker="w-auto", tool_config="auto")
    assert worker_client(auto).get(api(auto, "track-proposals/")).status_code == 200


def test_track_proposals_grouped_doubtful_first_on_the_task_frames(scene, settings):
    _tracks(scene)
    settings.SANE_PROPOSAL_MIN_SCORE = "0.15"  # the score under which the tool hides a proposal hides a track too
    a = make_assignment(scene, end=3, tool_config="auto", gold=())
    body = worker_client(a).get(api(a, "track-proposals/")).json()
    # the newest run only: the old run's track 5 is left out
    assert [t["key"] for t in body] == [2, 3, 1]  # confidence ascending: doubtful first; track 4 lies outside 0-3
    assert [t["confidence"] for t in body] == [0.2, 0.5, 0.9]
    settings.SANE_PROPOSAL_MIN_SCORE = "0.3"
    assert [t["key"] for t in worker_client(a).get(api(a, "track-proposals/")).json()] == [3, 1]
    settings.SANE_PROPOSAL_MIN_SCORE = "0.15"
    by = {t["key"]: t for t in body}
    assert [f["frame"] for f in by[1]["frames"]] == [0, 1, 2, 3]  # frame 4 is not the task's
    assert [f["frame"] for f in by[2]["frames"]] == [1, 2] and [f["frame"] for f in by[3]["frames"]] == [3]
    assert by[1]["class_name"] == "Car" and by[2]["class_name"] == "Pedestrian"
    assert by[3]["class_name"] is None  # Bus is not in the ontology
    assert by[1]["frames"][2]["box"] == pytest.approx([12.0, 3.0, -1.0, 4.0, 1.8, 1.5, 0.1])
    assert by[1]["frames"][2]["point_count"] == 52
    assert all(t["decision"] is None and t["track_id"] is None for t in body)


def _event(kind, **data):
    return {"uid": str(uuid.uuid4()), "kind": kind, "frame": 0, "data": data, "client_time": timezone.now().isoformat()}


def test_decisions_are_answered_from_the_newest_event(scene, settings):
    _tracks(scene)
    settings.SANE_PROPOSAL_MIN_SCORE = "0.15"  # every track of _tracks shown
    a = make_assignment(scene, end=3, tool_config="auto")
    c = worker_client(a)
    events = [_event("track_accept", track_key=1, track_id=0, frames=[0, 1, 2, 3]),
              _event("track_reject", track_key=2), _event("track_reject", track_key=3),
              _event("track_reopen", track_key=3)]
    res = c.post(api(a, "sync/"), {"ops": [], "events": events}, format="json").json()
    assert res["events_stored"] == 4 and not res.get("events_refused")
    by = {t["key"]: t for t in c.get(api(a, "track-proposals/")).json()}
    assert (by[1]["decision"], by[1]["track_id"]) == ("accepted", 0)
    assert (by[2]["decision"], by[2]["track_id"]) == ("rejected", None)
    assert by[3]["decision"] is None  # rejected, then undone
    # bad decisions are refused one by one, with the reason
    bad = [_event("track_accept", track_key=1, track_id=0, frames=[0, 9]), _event("track_reject", track_key="x"),
           _event("track_accept", track_key=1, track_id=-1, frames=[0])]
    refused = c.post(api(a, "sync/"), {"ops": [], "events": bad}, format="json").json()["events_refused"]
    assert [r["index"] for r in refused] == [0, 1, 2]
    assert "frame 9" in refused[0]["detail"] and "track_key" in refused[1]["detail"]
    assert "track_id" in refused[2]["detail"]
    # an assignment without the tracks feature records no decision
    full = make_assignment(scene, end=3, worker="w-full", tool_config="full")
    refused = worker_client(full).post(api(full, "sync/"), {"ops": [], "events": [_event("track_reject", track_key=2)]},
                                       format="json").json()["events_refused"]
    assert len(refused) == 1 and "tracks feature" in refused[0]["detail"]
    assert not AnnotationEvent.objects.filter(assignment=full, kind="track_reject").exists()


def test_a_track_box_needs_the_tracks_feature(scene):
    state = {"frame": 0, "track_id": 0, "class_name": "Car", "source": "track", "interpolated": True,
             "box": [10, 3, -1, 4, 1.8, 1.5, 0.1]}
    full = make_assignment(scene, end=3, worker="w-full", tool_config="full")
    c = worker_client(full)
    res = c.post(api(full, "boxes/"), {"uid": str(uuid.uuid4()), **state}, format="json")
    assert res.status_code == 403 and not Box.objects.filter(assignment=full).exists()
    op = {"id": "1", "op": "create", "uid": str(uuid.uuid4()), "state": state}
    synced = c.post(api(full, "sync/"), {"ops": [op], "events": []}, format="json").json()
    assert synced["results"][0]["status"] == 403 and not Box.objects.filter(assignment=full).exists()
    auto = make_assignment(scene, end=3, worker="w-auto", tool_config="auto")
    op = {"id": "2", "op": "create", "uid": str(uuid.uuid4()), "state": state}
    synced = worker_client(auto).post(api(auto, "sync/"), {"ops": [op], "events": []}, format="json").json()
    assert synced["results"][0]["status"] == 201
    row = Box.objects.get(assignment=auto)
    assert row.source == "track" and row.interpolated
