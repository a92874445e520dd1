"""Bad input never makes a server error: strict types, unknown fields refused, bounded sizes, no NUL,
one JSON error shape (``{"detail": ..., "errors"?: {...}}``), and /sync/ refusing only the bad items."""

from __future__ import annotations

import json
import uuid

import pytest

from tasks.models import AnnotationEvent, Box
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, api_sequence, make_assignment, new_box, scene, worker_client  # noqa: F401

pytestmark = pytest.mark.django_db


def _is_error(res, status):
    assert res.status_code == status, (res.status_code, res.content[:300])
    assert res["Content-Type"].startswith("application/json")
    body = res.json()
    assert isinstance(body["detail"], str) and body["detail"]
    return body


def test_sync_refuses_a_bad_event_alone_and_stores_the_rest(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    events = [{"uid": "good1", "kind": "frame_view", "frame": 0},
              {"uid": "bad-box", "kind": "focus", "box": "not-a-uuid"},
              {"uid": "bad-nul-key", "kind": "focus", "data": {"note": "ok"}},
              {"uid": "good2", "kind": "frame_view", "frame": 1}]
    res = c.post(api(a, "sync/"), {"events": events}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["events_stored"] == 3
    assert [(r["index"], r["uid"], r["status"]) for r in body["events_refused"]] == [(1, "bad-box", 400)]
    assert "box" in body["events_refused"][0]["detail"]
    assert set(AnnotationEvent.objects.filter(assignment=a).values_list("uid", flat=True)) >= {"good1", "good2"}
    # the same through /events/: the whole (small) batch is refused with 400, no server error
    bad = c.post(api(a, "events/"), {"events": [{"kind": "focus", "box": "xyz"}]}, format="json")
    assert "box" in json.dumps(_is_error(bad, 400)["errors"])


def test_sync_refuses_a_bad_op_alone(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    good, bad = str(uuid.uuid4()), str(uuid.uuid4())
    state = {"frame": 0, "class_name": "Car", "box": [10, 2, -0.9, 4, 1.7, 1.5, 0.3]}
    ops = [{"id": "1", "op": "create", "uid": bad, "state": {**state, "locked": "no"}},
           {"id": "2", "op": "create", "uid": good, "state": state},
           {"id": "3", "op": "create", "uid": "nope", "state": state},
           "not an object"]
    res = c.post(api(a, "sync/"), {"ops": ops}, format="json")
    assert res.status_code == 200, res.content
    results = res.json()["results"]
    assert [r["status"] for r in results] == [400, 201, 400, 400]
    assert "locked" in results[0]["detail"] and results[2]["uid"] is None
    assert Box.objects.filter(uid=good).exists() and not Box.objects.filter(uid=bad).exists()


def test_nul_and_lone_surrogates_are_refused(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    for text in ('{"events": [{"kind": "focus", "data": {"x": "a\\u0000b"}}]}',
                 '{"events": [{"kind": "focus", "data": {"x": "\\ud800"}}]}',
                 '{"events": [{"kind": "fo\\u0000cus"}]}'):
        for path in ("events/", "sync/"):
            res = c.generic("POST", api(a, path), text, content_type="application/json")
            assert "NUL" in _is_error(res, 400)["detail"] or "surrogate" in res.json()["detail"]
    assert not AnnotationEvent.objects.filter(assignment=a).exists()


def test_one_click_params_of_the_wrong_type(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    for radius in ("abc", [1, 2], True, None):
        res = c.post(api(a, "frames/0/oneclick/"), {"click": [10, 2, -0.5], "params": {"radius": radius}},
                     format="json")
        assert "radius" in _is_error(res, 400)["detail"]
    res = c.post(api(a, "frames/0/oneclick/"), {"click": [10, 2, -0.5], "params": {"min_points": 2.5}},
                 format="json")
    _is_error(res, 400)


def test_deep_json_and_big_bodies(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    deep = '{"events": ' + "[" * 100_000 + "]" * 100_000 + "}"
    assert "nested" in _is_error(c.generic("POST", api(a, "events/"), deep, content_type="application/json"),
                                 400)["detail"]
    mid = '{"events": [{"kind": "focus", "data": ' + '{"a": ' * 40 + "1" + "}" * 40 + "}]}"
    _is_error(c.generic("POST", api(a, "sync/"), mid, content_type="application/json"), 400)
    big = json.dumps({"events": [{"kind": "focus", "data": {"x": "y" * 10_000_000}}]})
    res = c.generic("POST", api(a, "sync/"), big, content_type="application/json")
    assert "larger than" in _is_error(res, 413)["detail"]


def test_strict_types_and_unknown_fields(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    body = _is_error(new_box(c, a, locked="no"), 400)
    assert "locked" in body["errors"]
    _is_error(new_box(c, a, frame="0"), 400)
    _is_error(new_box(c, a, box=["1", 2, 3, 4, 5, 6, 7]), 400)
    assert "colour" in _is_error(new_box(c, a, colour="red"), 400)["errors"]
    created = new_box(c, a).json()
    res = c.patch(api(a, f"boxes/{created['uid']}/"), {"version": created["version"], "frame": 3}, format="json")
    assert "frame" in _is_error(res, 400)["errors"]
    assert Box.objects.get(uid=created["uid"]).frame.index == 0
    _is_error(c.patch(api(a, "settings/"), {"show_proposals": "yes"}, format="json"), 400)
    _is_error(c.get(api(a, "boxes/"), {"frame": "abc"}), 400)
    _is_error(c.delete(api(a, f"boxes/{created['uid']}/") + "?version=x"), 400)
    _is_error(c.generic("POST", api(a, "sync/"), "{not json", content_type="application/json"), 400)
    _is_error(c.generic("POST", api(a, "sync/"), "[1, 2]", content_type="application/json"), 400)
    _is_error(c.post(api(a, "sync/"), {"events": [{"kind": "x"}] * 1001}, format="json"), 400)


def test_api_not_found_is_json(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _is_error(c.get(api(a, "boxes/not-a-uuid/")), 404)
    _is_error(c.get(api(a, f"boxes/{uuid.uuid4()}/")), 404)
    _is_error(c.get("/api/nothing-here/"), 404)
