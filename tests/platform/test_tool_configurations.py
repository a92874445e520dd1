"""Tool configurations, enforced: the assignment info lists only what the configuration enables, and
the API refuses the rest with a clear 403 (so an experiment cannot leak); older values are still read.
The "action" events of the actions-per-object measure are accepted and counted."""

from __future__ import annotations

import uuid

import pytest

from tasks.configurations import configuration_name, features_for, trackers_for
from tasks.effort import actions_per_object
from tasks.models import AnnotationEvent, Box
from tasks.qa import compute
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import (  # noqa: F401 - fixtures
    api,
    api_sequence,
    make_assignment,
    new_box,
    scene,
    worker_client,
)

pytestmark = pytest.mark.django_db
BOX = [10, 2, -1, 4, 2, 1.5, 0]


@pytest.mark.parametrize("value, name, features", [
    ("baseline", "baseline", ("draw",)),
    ("full", "full", ("draw", "oneclick", "motion", "guided", "proposals")),
    ("all", "full", ("draw", "oneclick", "motion", "guided", "proposals")),
    ("", "full", ("draw", "oneclick", "motion", "guided", "proposals")),
    ("manual", "baseline", ("draw",)),
    ("none", "baseline", ("draw",)),
    ("tracking", "guided", ("draw", "motion", "guided")),
    ("oneclick+tracking", "draw+oneclick+motion+guided", ("draw", "oneclick", "motion", "guided")),
    ("draw+motion", "motion", ("draw", "motion")),
    ("box", "box", ("draw",)),  # an unknown word enables nothing and stays visible as written
])
def test_stored_values_are_read(value, name, features):
    assert configuration_name(value) == name
    assert features_for(value) == features


def test_trackers_follow_the_features():
    assert trackers_for("baseline") == trackers_for("oneclick") == ("copy",)
    assert trackers_for("motion") == ("copy", "motion")
    assert trackers_for("guided") == trackers_for("full") == trackers_for("all") == ("copy", "motion", "guided")


def _track(client, a, method):
    return client.post(api(a, "frames/0/track/"), {"method": method, "boxes": [{"track_id": 0, "box": BOX}]},
                       format="json")


def test_baseline_refuses_every_assist_with_a_clear_403(scene):
    a = make_assignment(scene, tool_config="baseline")
    c = worker_client(a)
    info = c.get(api(a)).json()
    assert info["configuration"] == "baseline" and info["features"] == ["draw"] and info["trackers"] == ["copy"]
    assert info["settings"]["tracker"] == "copy"
    refused = {
        "one-click": c.post(api(a, "frames/0/oneclick/"), {"click": [10, 0, 0]}, format="json"),
        "re-fit": c.post(api(a, "frames/0/refit/"), {"box": BOX}, format="json"),
        "height": c.post(api(a, "frames/0/estimate-height/"), {"box": BOX}, format="json"),
        "proposals": c.get(api(a, "frames/0/proposals/")),
        "guided": _track(c, a, "guided"),
        "motion": _track(c, a, "motion"),
        "one-click box": new_box(c, a, source="one_click"),
        "proposal box": new_box(c, a, source="proposal"),
        "tracker setting": c.patch(api(a, "settings/"), {"tracker": "guided"}, format="json"),
    }
    for what, res in refused.items():
        assert res.status_code == 403, what
        body = res.json()
        assert "not part of this assignment" in body["detail"] and "'baseline'" in body["detail"], body
        assert body["configuration"] == "baseline" and body["features"] == ["draw"]
    assert "One-click" in refused["one-click"].json()["detail"]
    assert "guided" in refused["guided"].json()["detail"]
    # what the baseline has: drawing, editing, copying to the next frame
    assert _track(c, a, "copy").status_code == 200
    assert new_box(c, a).status_code == 201
    # the batch path refuses the same (one result per write)
    op = {"id": "op1", "op": "create", "uid": str(uuid.uuid4()),
          "state": {"frame": 1, "class_name": "Car", "source": "proposal", "box": BOX}}
    result = c.post(api(a, "sync/"), {"ops": [op]}, format="json").json()["results"][0]
    assert result["status"] == 403 and "Proposals" in result["detail"]
    assert not Box.objects.filter(assignment=a, source="proposal").exists()


def test_motion_and_guided_allow_their_trackers_only(scene):
    motion = make_assignment(scene, tool_config="motion", worker="m")
    c = worker_client(motion)
    info = c.get(api(motion)).json()
    assert info["features"] == ["draw", "motion"] and info["trackers"] == ["copy", "motion"]
    assert info["settings"]["tracker"] == "motion"  # the project's default (guided) is not allowed here
    assert _track(c, motion, "motion").status_code == 200
    assert _track(c, motion, "guided").status_code == 403
    assert c.post(api(motion, "frames/0/oneclick/"), {"click": [10, 0, 0]}, format="json").status_code == 403
    guided = make_assignment(scene, tool_config="guided", worker="g")
    g = worker_client(guided)
    assert g.get(api(guided)).json()["trackers"] == ["copy", "motion", "guided"]
    assert _track(g, guided, "guided").status_code == 200
    assert g.get(api(guided, "frames/0/proposals/")).status_code == 403


def test_full_and_the_legacy_all_enable_everything(scene):
    for value, worker in (("full", "f"), ("all", "old")):
        a = make_assignment(scene, tool_config=value, worker=worker)
        info = worker_client(a).get(api(a)).json()
        assert info["configuration"] == "full" and info["tool_config"] == value
        assert info["features"] == ["draw", "oneclick", "motion", "guided", "proposals"]
        assert info["trackers"] == ["copy", "motion", "guided"]
        assert worker_client(a).get(api(a, "frames/0/proposals/")).status_code == 200


def test_action_events_are_stored_linked_and_counted(scene):
    a = make_assignment(scene, tool_config="baseline")
    c = worker_client(a)
    uid = str(uuid.uuid4())
    op = {"id": "op1", "op": "create", "uid": uid, "state": {"frame": 0, "class_name": "Car", "box": BOX}}
    events = [{"uid": "e1", "kind": "action", "frame": 0, "box": uid, "data": {"what": "draw"}}]
    events += [{"uid": f"k{i}", "kind": "action", "frame": 0, "box": uid, "data": {"what": "key", "op": "move"}}
               for i in range(3)]
    res = c.post(api(a, "sync/"), {"ops": [op], "events": events}, format="json").json()
    assert res["results"][0]["status"] == 201 and res["events_stored"] == 4
    box = Box.objects.get(uid=uid)
    # the box was created by the same batch: its action events still point at it
    assert AnnotationEvent.objects.filter(kind="action", box=box).count() == 4
    # a resent batch is stored once; an action must say what it was
    assert c.post(api(a, "events/"), {"events": events[:1]}, format="json").json()["stored"] == 0
    bad = c.post(api(a, "events/"), {"events": [{"kind": "action", "data": {"what": "dance"}}]}, format="json")
    assert bad.status_code == 400 and "data.what" in bad.json()["detail"]
    assert c.post(api(a, "events/"), {"events": [{"kind": "action", "frame": 1, "data": {"what": "carry"}}]},
                  format="json").json()["stored"] == 1
    got = actions_per_object(a, [box])
    assert got == {"actions": 5, "objects": 1, "per_object": 5.0, "by_what": {"carry": 1, "draw": 1, "key": 3}}
    assert actions_per_object(a, [])["per_object"] is None
    # QA's per-assignment data carries it for the reports
    a.status = "submitted"
    a.save()
    data = compute(a.task)["data"]
    assert data["assignments"][str(a.pk)]["actions"]["actions"] == 5
    assert data["assignments"][str(a.pk)]["tool_config"] == "baseline"
