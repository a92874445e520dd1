"""Keyframe interpolation (``interpolate/``), interpolated boxes (``Box.interpolated``), one size per
track (``track-size/``, one-click with ``track_id``) on the 5-frame scene of test_api."""

from __future__ import annotations

import uuid

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.models import AnnotationEvent, Box
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import (  # noqa: F401
    api,
    api_sequence,
    error_body,
    first_car,
    make_assignment,
    new_box,
    reference_box,
    scene,
    simulated_click,
    worker_client,
)

pytestmark = pytest.mark.django_db


# --- interpolation --------------------------------------------------------------------------------

def test_interpolate_fills_the_frames_between_two_keyframes(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    ka, kb = reference_box(scene, ref.track_id, 0).as_array(), reference_box(scene, ref.track_id, 4).as_array()
    out = {}
    for method in ("motion", "guided"):
        res = c.post(api(a, "frames/0/interpolate/"), {"track_id": 3, "to_frame": 4, "box": ka.tolist(),
                                                       "to_box": kb.tolist(), "method": method}, format="json")
        assert res.status_code == 200, res.content
        body = res.json()
        assert body["track_id"] == 3 and body["from_frame"] == 0 and body["to_frame"] == 4
        assert body["method"] == method and len(body["size"]) == 3
        assert [b["frame"] for b in body["boxes"]] == [1, 2, 3]
        out[method] = body
        for b in body["boxes"]:
            got = np.array(b["box"])
            assert bev_iou(got, reference_box(scene, ref.track_id, b["frame"]).as_array()) >= 0.5
            np.testing.assert_allclose(got[3:6], body["size"], atol=1e-6)  # one size for the track
    # the keyframes may come in either order: from frame 4 back to frame 0, the same boxes
    back = c.post(api(a, "frames/4/interpolate/"), {"track_id": 3, "to_frame": 0, "box": kb.tolist(),
                                                    "to_box": ka.tolist(), "method": "motion"}, format="json").json()
    assert back["from_frame"] == 0 and back["to_frame"] == 4
    for x, y in zip(back["boxes"], out["motion"]["boxes"]):
        np.testing.assert_allclose(x["box"], y["box"], atol=1e-6)
    # the default is the best tracker the annotator's configuration allows
    res = c.post(api(a, "frames/0/interpolate/"), {"track_id": 3, "to_frame": 2, "box": ka.tolist(),
                                                   "to_box": kb.tolist()}, format="json").json()
    assert res["method"] == "guided" and [b["frame"] for b in res["boxes"]] == [1]
    assert AnnotationEvent.objects.filter(assignment=a, kind="interpolate").count() == 4
    assert not Box.objects.exists()  # nothing is stored: the tool writes the boxes


def test_interpolate_bad_input_and_configurations(scene, settings):
    a = make_assignment(scene)
    c = worker_client(a)
    box = [10, 2, -1, 4, 2, 1.5, 0]
    good = {"track_id": 3, "to_frame": 4, "box": box, "to_box": box}
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "to_frame": 1}, format="json"))  # none between
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "to_frame": 0}, format="json"))
    body = error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "speed": 3}, format="json"))
    assert "speed" in body["errors"]
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "method": "copy"}, format="json"))
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "to_box": box[:5]}, format="json"))
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "track_id": -1}, format="json"))
    error_body(c.post(api(a, "frames/0/interpolate/"), {**good, "box": [10, 2, -1, 0, 2, 1.5, 0]}, format="json"))
    missing = dict(good)
    del missing["to_box"]
    assert "to_box" in error_body(c.post(api(a, "frames/0/interpolate/"), missing, format="json"))["errors"]
    assert c.post(api(a, "frames/0/interpolate/"), {**good, "to_frame": 9}, format="json").status_code == 404
    settings.SANE_CARRY_MAX_STEPS = 2
    assert "at most 2 frames" in error_body(c.post(api(a, "frames/0/interpolate/"), good, format="json"))["detail"]
    settings.SANE_CARRY_MAX_STEPS = 1000
    # the baseline has no interpolation; the motion configuration has its path, not the guided search
    base = make_assignment(scene, tool_config="baseline", worker="w-base")
    assert "baseline" in error_body(worker_client(base).post(api(base, "frames/0/interpolate/"), good,
                                                               format="json"), 403)["detail"]
    motion = make_assignment(scene, tool_config="motion", worker="w-motion")
    mc = worker_client(motion)
    error_body(mc.post(api(motion, "frames/0/interpolate/"), {**good, "method": "guided"}, format="json"), 403)
    res = mc.post(api(motion, "frames/0/interpolate/"), good, format="json")
    assert res.status_code == 200 and res.json()["method"] == "motion"


# --- the interpolated mark --------------------------------------------------------------------------

def test_interpolated_boxes_keep_the_mark_until_touched_or_confirmed(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    u1, u2, u3 = (str(uuid.uuid4()) for _ in range(3))
    state = {"frame": 1, "track_id": 5, "class_name": "Car", "source": "tracked", "box": [10, 2, -1, 4, 2, 1.5, 0],
             "interpolated": True}
    ops = [{"id": "o1", "op": "create", "uid": u1, "state": state},
           {"id": "o2", "op": "create", "uid": u2, "state": {**state, "frame": 2}},
           {"id": "o3", "op": "create", "uid": u3, "state": {**state, "frame": 3, "interpolated": False}}]
    res = c.post(api(a, "sync/"), {"ops": ops}, format="json").json()
    assert [r["status"] for r in res["results"]] == [201, 201, 201]
    assert [r["box"]["interpolated"] for r in res["results"]] == [True, True, False]
    shown = {b["uid"]: b for b in c.get(api(a, "boxes/")).json()}
    assert shown[u1]["interpolated"] and not shown[u3]["interpolated"]
    # an edit (moved) clears it
    moved = c.patch(api(a, f"boxes/{u1}/"), {"version": 1, "box": [10.5, 2, -1, 4, 2, 1.5, 0]}, format="json").json()
    assert moved["interpolated"] is False and moved["version"] == 2
    # the explicit confirm: interpolated false alone
    confirmed = c.patch(api(a, f"boxes/{u2}/"), {"version": 1, "interpolated": False}, format="json").json()
    assert confirmed["interpolated"] is False
    assert Box.objects.get(uid=u2).interpolated is False
    # undo puts the mark back (the change names it)
    undone = c.patch(api(a, f"boxes/{u2}/"), {"version": 2, "interpolated": True}, format="json").json()
    assert undone["interpolated"] is True
    # a lock is a touch too
    locked = c.patch(api(a, f"boxes/{u2}/"), {"version": 3, "locked": True}, format="json").json()
    assert locked["interpolated"] is False
    # a create through boxes/ takes it as well
    res = new_box(c, a, frame=4, track_id=5, interpolated=True)
    assert res.status_code == 201 and res.json()["interpolated"] is True
    assert new_box(c, a, frame=0, track_id=5, interpolated="yes").status_code == 400


# --- one size per track ----------------------------------------------------------------------------

def test_track_size_from_the_best_seen_frames(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    refs = [reference_box(scene, ref.track_id, i).as_array() for i in range(5)]
    boxes = []
    for i, r in enumerate(refs):  # the worker's boxes: frame 2 seen badly (short and low)
        b = r.copy()
        if i == 2:
            b[3], b[5] = b[3] * 0.6, b[5] * 0.7
        boxes.append({"frame": i, "box": b.tolist()})
    res = c.post(api(a, "track-size/"), {"boxes": boxes}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    size = np.array(body["size"])
    np.testing.assert_allclose(size, np.median([r[3:6] for r in refs], axis=0), rtol=0.15)
    assert [b["frame"] for b in body["boxes"]] == list(range(5))
    assert all(b["points"] >= 0 for b in body["boxes"])
    for given, out in zip(boxes, body["boxes"]):
        got, was = np.array(out["box"]), np.array(given["box"])
        np.testing.assert_allclose(got[3:6], size, atol=1e-9)
        assert got[2] - got[5] / 2 == pytest.approx(was[2] - was[5] / 2, abs=1e-9)  # the bottom stays
        np.testing.assert_allclose(got[[0, 1, 6]], was[[0, 1, 6]], atol=1e-9)
    assert AnnotationEvent.objects.filter(assignment=a, kind="track_size").count() == 1


def test_track_size_bad_input_caps_and_configurations(scene, settings):
    a = make_assignment(scene)
    c = worker_client(a)
    box = [10, 2, -1, 4, 2, 1.5, 0]
    error_body(c.post(api(a, "track-size/"), {"boxes": []}, format="json"))
    error_body(c.post(api(a, "track-size/"), {"boxes": [{"frame": 0, "box": box}] * 2}, format="json"))
    assert "size" in error_body(c.post(api(a, "track-size/"), {"boxes": [{"frame": 0, "box": box}], "size": 1},
                                         format="json"))["errors"]
    error_body(c.post(api(a, "track-size/"), {"boxes": [{"frame": 0, "box": box}], "best": 0}, format="json"))
    assert c.post(api(a, "track-size/"), {"boxes": [{"frame": 8, "box": box}]}, format="json").status_code == 404
    settings.SANE_TRACK_SIZE_MAX_BOXES = 1
    body = error_body(c.post(api(a, "track-size/"), {"boxes": [{"frame": 0, "box": box}, {"frame": 1, "box": box}]},
                               format="json"))
    assert "at most 1" in body["detail"]
    for config in ("baseline", "motion", "oneclick"):
        other = make_assignment(scene, tool_config=config, worker=f"w-{config}")
        error_body(worker_client(other).post(api(other, "track-size/"), {"boxes": [{"frame": 0, "box": box}]},
                                               format="json"), 403)


def _plain_oneclick(scene):
    """(assignment, client, the first car's reference, its click, one-click's answer on frame 0
    with no track named)."""
    a = make_assignment(scene)
    c = worker_client(a)
    frame, ref = first_car(scene, 0)
    click = simulated_click(frame, ref)
    return a, c, ref, click, c.post(api(a, "frames/0/oneclick/"), {"click": click}, format="json").json()


def test_one_click_in_a_sequence_takes_the_track_size(scene):
    a, c, ref, click, plain = _plain_oneclick(scene)
    assert plain["ok"] and plain["track_size"] is None
    # the track has a box on frame 1 with a size of its own
    sized = np.array(reference_box(scene, ref.track_id, 1).as_array())
    sized[3:6] = [4.4, 1.9, 1.6]
    assert new_box(c, a, frame=1, box=sized.tolist(), track_id=8).status_code == 201
    joined = c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": 8}, format="json").json()
    assert joined["ok"] and joined["track_size"] == pytest.approx([4.4, 1.9, 1.6])
    got, own = np.array(joined["box"]), np.array(plain["box"])
    np.testing.assert_allclose(got[3:6], [4.4, 1.9, 1.6], atol=1e-9)
    np.testing.assert_allclose(got[:2], own[:2], atol=1e-9)  # where one-click put it
    # ... facing the way the track's box faces (turned by 180 degrees when one-click's did not)
    turn = {"kept": 0.0, "turned": np.pi}[joined["track_front"]]
    assert np.cos(got[6] - own[6] - turn) == pytest.approx(1.0)
    assert got[2] - got[5] / 2 == pytest.approx(own[2] - own[5] / 2, abs=1e-9)  # on the same ground
    # a track with no box elsewhere: one-click's own size
    alone = c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": 99}, format="json").json()
    assert alone["track_size"] is None and alone["track_front"] is None and np.allclose(alone["box"], plain["box"])
    error_body(c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": "x"}, format="json"))
    error_body(c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": -3}, format="json"))


def test_one_click_in_a_sequence_faces_the_way_the_track_faces(scene):
    a, c, ref, click, plain = _plain_oneclick(scene)
    assert plain["ok"]
    own = np.array(plain["box"])
    f0, f1 = (scene.frames.get(index=i) for i in (0, 1))
    p0 = f0.pose_array() if f0.pose_array() is not None else np.eye(4)
    p1 = f1.pose_array() if f1.pose_array() is not None else np.eye(4)
    # the annotator's box of the track on frame 1 faces, in the world, with one-click's box (track 5)
    # and against it (track 6): the new box keeps its front for the one, is turned for the other
    along = np.array(reference_box(scene, ref.track_id, 1).as_array())
    world = own[6] + np.arctan2(p0[1, 0], p0[0, 0])
    along[6] = world - np.arctan2(p1[1, 0], p1[0, 0])
    against = along.copy()
    against[6] += np.pi
    assert new_box(c, a, frame=1, box=along.tolist(), track_id=5).status_code == 201
    assert new_box(c, a, frame=1, box=against.tolist(), track_id=6).status_code == 201
    kept = c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": 5}, format="json").json()
    turned = c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": 6}, format="json").json()
    assert kept["track_front"] == "kept" and np.cos(kept["box"][6] - own[6]) == pytest.approx(1.0)
    assert turned["track_front"] == "turned" and np.cos(turned["box"][6] - own[6]) == pytest.approx(-1.0)
    np.testing.assert_allclose(turned["box"][:2], own[:2], atol=1e-9)


def test_schema_documents_the_new_endpoints(admin_client):
    schema = admin_client.get("/api/schema/").content.decode()
    for path in ("/api/assignments/{id}/frames/{index}/carry/", "/api/assignments/{id}/frames/{index}/interpolate/",
                 "/api/assignments/{id}/track-size/"):
        assert path in schema
    for word in ("interpolated", "direction", "stopped_at", "track_size", "carry_max_steps"):
        assert word in schema
