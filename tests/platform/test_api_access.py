"""Who may use an assignment: a worker's link opens its own assignment only; staff log in; reference
boxes, DontCare regions and gold frames never reach a worker, whatever endpoint it calls."""

from __future__ import annotations

import json
import re
import uuid

import numpy as np
import pytest
from django.contrib.auth import get_user_model
from rest_framework.test import APIClient

from tasks.actions.annotators import set_blocked
from tasks.models import DontCareRegion, ReferenceBox
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import (  # noqa: F401 - fixtures
    api,
    api_sequence,
    capability,
    first_car,
    make_assignment,
    new_box,
    scene,
    simulated_click,
    worker_client,
)

pytestmark = pytest.mark.django_db


def _every_endpoint(client, a):
    """(method, path, body) of every endpoint a worker can call, with valid bodies."""
    box = [12.0, 3.0, -0.9, 3.5, 1.5, 1.4, 0.3]
    uid = str(uuid.uuid4())
    return [
        ("get", api(a), None),
        ("get", api(a, "frames/0/points"), None),
        ("get", api(a, "frames/0/proposals/"), None),
        ("post", api(a, "frames/0/oneclick/"), {"click": [12.0, 3.2, -0.5]}),
        ("post", api(a, "frames/0/refit/"), {"box": box}),
        ("post", api(a, "frames/0/estimate-height/"), {"box": box}),
        ("post", api(a, "frames/0/track/"), {"method": "guided", "boxes": [{"track_id": 0, "box": box}]}),
        ("post", api(a, "boxes/"), {"uid": uid, "frame": 0, "class_name": "Car", "box": box}),
        ("get", api(a, "boxes/"), None),
        ("get", api(a, "boxes/?deleted=1"), None),
        ("get", api(a, f"boxes/{uid}/"), None),
        ("patch", api(a, f"boxes/{uid}/"), {"version": 1, "locked": True}),
        ("post", api(a, "sync/"), {"ops": [], "events": [{"kind": "frame_view", "frame": 0}]}),
        ("post", api(a, "events/"), {"events": [{"kind": "activity"}]}),
        ("get", api(a, "settings/"), None),
        ("patch", api(a, "settings/"), {"point_size": 3}),
        ("get", api(a, "timing/"), None),
    ]


def _call(client, method, path, body):
    return getattr(client, method)(path, body, format="json") if body is not None else getattr(client, method)(path)


def test_a_worker_link_opens_its_own_assignment_only(scene):
    mine = make_assignment(scene, worker="alice")
    theirs = make_assignment(scene, start=0, end=2, worker="bob")
    alice = worker_client(mine)
    for method, path, body in _every_endpoint(alice, mine):
        assert _call(alice, method, path, body).status_code in (200, 201), (method, path)
    for method, path, body in _every_endpoint(alice, theirs) + [("post", api(theirs, "submit/"), None)]:
        res = _call(alice, method, path, body)
        assert res.status_code == 403, (method, path, res.status_code)
        assert "own assignment only" in res.json()["detail"]
    assert not theirs.boxes.exists()
    # a forged or tampered capability is refused, as is no capability at all
    forged = APIClient()
    valid = capability(mine)
    forged.credentials(HTTP_X_SANE_CAPABILITY=valid[:-1] + ("A" if valid[-1] != "A" else "B"))
    assert forged.get(api(mine)).status_code == 401
    token_only = APIClient()
    token_only.credentials(HTTP_X_SANE_CAPABILITY=mine.token)
    assert token_only.get(api(mine)).status_code == 401
    assert APIClient().get(api(mine)).status_code in (401, 403)
    # the pages: a link opens the tool; a bad link says why
    link = capability(mine)  # signed once: a second signature made a second later differs
    page = APIClient().get(f"/annotate/{link}/")
    assert page.status_code == 200 and b"annotate/main.js" in page.content
    assert page["Referrer-Policy"] == "same-origin" and page["Cache-Control"] == "no-store"
    config = json.loads(re.search(rb'id="sane-config" type="application/json">(.*?)</script>', page.content).group(1))
    assert config["assignment"] == mine.pk and config["capability"] == link
    assert APIClient().get(f"/annotate/{mine.token}/").status_code == 403


def test_blocked_worker_is_refused(scene):
    a = make_assignment(scene, worker="mallory")
    set_blocked([a.annotator_id], True, reason="test")
    assert worker_client(a).get(api(a)).status_code == 403
    assert APIClient().get(f"/annotate/{capability(a)}/").status_code == 403


def test_staff_by_login_users_their_own(scene):
    users = get_user_model().objects
    staff = users.create_user("boss", password="pw-123456789", is_staff=True)
    annotator = users.create_user("ann", password="pw-123456789")
    other = users.create_user("other", password="pw-123456789")
    crowd = make_assignment(scene, worker="w9")
    owned = make_assignment(scene, start=0, end=2, worker=None, user=annotator)
    client = APIClient()
    client.force_login(staff)
    assert client.get(api(crowd)).status_code == 200 and client.get(api(owned)).status_code == 200
    crowd.refresh_from_db()
    assert crowd.status == "assigned" and crowd.started_at is None  # staff looking in does not start it
    client.force_login(annotator)
    assert client.get(api(owned)).status_code == 200
    assert client.get(api(crowd)).status_code == 403
    client.force_login(other)
    assert client.get(api(owned)).status_code == 403
    assert client.get("/api/assignments/999999/").status_code == 404
    # the staff page needs a login
    assert APIClient().get(f"/annotate/assignment/{owned.pk}/").status_code == 302
    client.force_login(annotator)
    assert client.get(f"/annotate/assignment/{owned.pk}/").status_code == 200
    assert client.get(f"/annotate/assignment/{crowd.pk}/").status_code == 403
    # a session write needs the CSRF token (the page hands it over)
    strict = APIClient(enforce_csrf_checks=True)
    strict.force_login(annotator)
    assert new_box(strict, owned).status_code == 403


def _numbers(obj, out):
    if isinstance(obj, dict):
        for v in obj.values():
            _numbers(v, out)
    elif isinstance(obj, list):
        if len(obj) == 7 and all(isinstance(v, (int, float)) for v in obj):
            out.append(np.array(obj, dtype=np.float64))
        for v in obj:
            _numbers(v, out)
    return out


def test_reference_boxes_never_reach_a_worker(scene):
    from tasks.actions import precompute

    # proposals of frame 0 exist too: they must not be the references either
    precompute.precompute_frame(scene.frames.get(index=0).pk, precompute.model_version())
    refs = np.array([r.as_array() for r in ReferenceBox.objects.filter(frame__scene=scene)])
    assert len(refs) >= 6 and DontCareRegion.objects.filter(frame__scene=scene).exists()
    a = make_assignment(scene, gold=(0, 2))
    c = worker_client(a)
    frame, ref = first_car(scene)
    # work like a worker: one-click a car, carry it, sync, then read everything back
    click = c.post(api(a, "frames/0/oneclick/"), {"click": simulated_click(frame, ref)}, format="json").json()
    assert click["ok"]
    new_box(c, a, box=click["box"], source="one_click")
    calls = _every_endpoint(c, a) + [("get", api(a, f"frames/{i}/proposals/"), None) for i in range(5)]
    seen = []
    for method, path, body in calls:
        res = _call(c, method, path, body)
        assert res.status_code < 300, (path, res.status_code)
        if res["Content-Type"].startswith("application/json"):
            text = res.content.decode()
            for word in ("reference", "DontCare", "dontcare", "gold", "bbox2d", "agreement"):
                assert word not in text, (path, word)
            seen.extend(_numbers(res.json(), []))
    assert seen
    for box in seen:  # no answer carries a reference box's seven numbers
        assert not np.any(np.all(np.abs(refs - box) < 1e-6, axis=1)), box
