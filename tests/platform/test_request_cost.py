"""What a request costs the server, as the load benchmark depends on it: every response says its
server time (``Server-Timing``), and a sync that brings nothing new writes nothing for it."""

from __future__ import annotations

import uuid

import pytest
from django.db import connection
from django.test.utils import CaptureQueriesContext

from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, api_sequence, make_assignment, scene, worker_client  # noqa: F401

pytestmark = pytest.mark.django_db


def test_responses_carry_their_server_time(scene, client):
    a = make_assignment(scene)
    res = worker_client(a).get(api(a, ""))
    name, _, dur = res["Server-Timing"].partition(";dur=")
    assert res.status_code == 200 and name == "app" and float(dur) >= 0
    assert client.get("/healthz")["Server-Timing"].startswith("app;dur=")


def _view(frame):
    return {"uid": uuid.uuid4().hex, "kind": "frame_view", "frame": frame}


def test_seeing_a_visited_frame_again_writes_no_visit(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    assert c.post(api(a, "sync/"), {"events": [_view(1)]}, format="json").status_code == 200
    a.refresh_from_db()
    assert a.visited_frames == [1] and a.last_frame == 1
    with CaptureQueriesContext(connection) as queries:
        res = c.post(api(a, "sync/"), {"events": [_view(1)]}, format="json")
    assert res.status_code == 200 and res.json()["events_stored"] == 1
    writes = [q["sql"] for q in queries.captured_queries if q["sql"].startswith("UPDATE")]
    assert not writes, writes
    # a new frame is still marked, and so is going back to an earlier one
    c.post(api(a, "sync/"), {"events": [_view(2)]}, format="json")
    c.post(api(a, "sync/"), {"events": [_view(1)]}, format="json")
    a.refresh_from_db()
    assert a.visited_frames == [1, 2] and a.last_frame == 1


def test_a_resent_write_and_event_are_found_in_one_look_up(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    uid = str(uuid.uuid4())
    op = {"id": "op-1", "op": "create", "uid": uid,
          "state": {"frame": 0, "class_name": "Car", "box": [10, 2, -0.9, 4, 1.7, 1.5, 0.3]}}
    body = {"ops": [op], "events": [{**_view(0), "uid": "ev-1"}]}
    first = c.post(api(a, "sync/"), body, format="json").json()
    again = c.post(api(a, "sync/"), body, format="json").json()
    assert first["results"][0]["status"] == 201 and again["results"][0]["status"] == 200
    assert again["results"][0]["box"]["version"] == first["results"][0]["box"]["version"] == 1
    assert first["events_stored"] == 1 and again["events_stored"] == 0
