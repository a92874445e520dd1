"""Backward carry (``track/`` with ``direction``) and carry to the end of the task (``carry/``) on the
5-frame scene of test_api (KITTI tracking 0006 where the real data is, else synthetic)."""

from __future__ import annotations

import time
from unittest import mock

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.actions import annotation as act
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
    worker_client,
)

pytestmark = pytest.mark.django_db


# --- backward carry (track/ direction) ----------------------------------------------------------

def test_track_backward_goes_to_the_previous_frame_with_each_tracker(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    last = reference_box(scene, ref.track_id, 4)
    prev = reference_box(scene, ref.track_id, 3)
    boxes = [{"track_id": 7, "box": last.as_array().tolist()}]
    out = {}
    for method in ("copy", "motion", "guided"):
        res = c.post(api(a, "frames/4/track/"), {"method": method, "boxes": boxes, "direction": "backward"},
                     format="json")
        assert res.status_code == 200, res.content
        body = res.json()
        assert body["to_frame"] == 3 and body["direction"] == "backward" and body["method"] == method
        out[method] = np.array(body["boxes"][0]["box"])
    np.testing.assert_allclose(out["copy"], last.as_array())
    assert bev_iou(out["guided"], prev.as_array()) >= 0.5
    # forward stays the default and says so
    res = c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": boxes}, format="json").json()
    assert res["to_frame"] == 1 and res["direction"] == "forward"
    # no frame before the task's first one
    assert c.post(api(a, "frames/0/track/"), {"boxes": boxes, "direction": "backward"},
                  format="json").status_code == 404
    error_body(c.post(api(a, "frames/4/track/"), {"boxes": boxes, "direction": "sideways"}, format="json"))
    event = AnnotationEvent.objects.filter(assignment=a, kind="track").order_by("-pk").first()
    assert event.data["direction"] == "forward"


def test_backward_history_is_the_later_frames_latest_first(scene):
    """A backward carry learns the motion from the track's boxes on the later frames, visited from
    the latest to the one next to the start (as the engine wants a backward history)."""
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    for i in (2, 3, 4):  # the annotator's boxes of track 5 on frames 2, 3, 4; plus one of another track
        res = new_box(c, a, frame=i, box=reference_box(scene, ref.track_id, i).as_array().tolist(), track_id=5)
        assert res.status_code == 201
    new_box(c, a, frame=3, box=(30, -8, -1, 4, 1.7, 1.5, 0), track_id=6)
    src = scene.frames.get(index=1)
    params = act.tracking_params(a)
    hist = act.engine.track_history(a, [5, 6], src, -1, params)
    times = [o.time for o in hist[0]]
    assert len(hist[0]) == 3 and times == sorted(times, reverse=True)  # frame 4 first, frame 2 last
    np.testing.assert_allclose(hist[0][0].box, reference_box(scene, ref.track_id, 4).as_array())
    assert len(hist[1]) == 1
    forward = act.engine.track_history(a, [5], scene.frames.get(index=4), 1, params)
    times = [o.time for o in forward[0]]
    assert len(times) == 2 and times == sorted(times)  # forward from frame 4: frames 2, 3, oldest first
    # the engine gets that history
    with mock.patch("tasks.actions.annotation.engine.track_next_frame", wraps=act.engine.track_next_frame) as spy:
        res = c.post(api(a, "frames/1/track/"), {"method": "motion", "direction": "backward",
                                                 "boxes": [{"track_id": 5, "box": reference_box(scene, ref.track_id, 1)
                                                            .as_array().tolist()}]}, format="json")
    assert res.status_code == 200, res.content
    given = spy.call_args.args[1][0]
    assert [o.time for o in given] == [o.time for o in hist[0]]
    assert spy.call_args.kwargs["time_next"] < spy.call_args.kwargs["time_prev"]
    assert spy.call_args.kwargs["method"] == "motion"  # the motion model (it reads the points for the height)
    # the motion model, knowing the motion, lands near the reference on frame 0
    assert bev_iou(np.array(res.json()["boxes"][0]["box"]), reference_box(scene, ref.track_id, 0).as_array()) >= 0.5


def test_backward_needs_the_tracker_of_the_configuration(scene):
    a = make_assignment(scene, tool_config="baseline")
    c = worker_client(a)
    boxes = [{"track_id": 0, "box": [10, 2, -1, 4, 2, 1.5, 0]}]
    body = error_body(c.post(api(a, "frames/2/track/"), {"method": "guided", "boxes": boxes,
                                                           "direction": "backward"}, format="json"), 403)
    assert "baseline" in body["detail"]
    res = c.post(api(a, "frames/2/track/"), {"method": "copy", "boxes": boxes, "direction": "backward"}, format="json")
    assert res.status_code == 200 and res.json()["to_frame"] == 1


# --- carry to the end (carry/) -------------------------------------------------------------------

def test_carry_to_the_end_forward_and_backward(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    boxes = [{"track_id": 1, "box": ref.as_array().tolist()}]
    res = c.post(api(a, "frames/0/carry/"), {"method": "guided", "boxes": boxes}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["from_frame"] == 0 and body["direction"] == "forward" and body["method"] == "guided"
    (track,) = body["tracks"]
    assert track["track_id"] == 1 and track["reason"] in act.CARRY_REASONS and track["message"]
    frames = [f["frame"] for f in body["frames"]]
    assert frames == list(range(1, 1 + track["carried"]))
    assert track["carried"] >= 2, track  # the car in front is seen on the next frames
    for f in body["frames"]:
        got = np.array(f["boxes"][0]["box"])
        assert bev_iou(got, reference_box(scene, ref.track_id, f["frame"]).as_array()) >= 0.5
        np.testing.assert_allclose(got[3:6], ref.as_array()[3:6], atol=1e-6)  # one size: the start box's
    if track["reason"] == "end":
        assert track["last_frame"] == 4 and track["stopped_at"] is None
    else:
        assert track["stopped_at"] == track["last_frame"] + 1
    assert AnnotationEvent.objects.filter(assignment=a, kind="carry").count() == 1

    # copy is always there: the box copied unchanged to every frame
    res = c.post(api(a, "frames/1/carry/"), {"method": "copy", "boxes": boxes}, format="json").json()
    assert [f["frame"] for f in res["frames"]] == [2, 3, 4] and res["tracks"][0]["reason"] == "end"
    assert all(np.allclose(f["boxes"][0]["box"], ref.as_array()) for f in res["frames"])

    last = reference_box(scene, ref.track_id, 4)
    res = c.post(api(a, "frames/4/carry/"), {"method": "guided", "direction": "backward",
                                             "boxes": [{"track_id": 1, "box": last.as_array().tolist()}]},
                 format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["direction"] == "backward"
    frames = [f["frame"] for f in body["frames"]]
    assert frames == list(range(3, 3 - body["tracks"][0]["carried"], -1))  # in carry order
    ious = [bev_iou(np.array(f["boxes"][0]["box"]), reference_box(scene, ref.track_id, f["frame"]).as_array())
            for f in body["frames"]]
    # on the synthetic street the best-seen car drives behind the sensor at its speed, seen end-on:
    # carried back, the world-static prior puts it toward the sensor, and only the search's
    # free-space cue (no box in front of the visible face) pulls it back
    assert min(ious) >= 0.5, ious


def test_carry_stops_at_a_frame_that_has_the_track_already(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    mine = reference_box(scene, ref.track_id, 3).as_array().tolist()
    assert new_box(c, a, frame=3, box=mine, track_id=2).status_code == 201
    res = c.post(api(a, "frames/0/carry/"), {"method": "copy", "boxes": [
        {"track_id": 2, "box": ref.as_array().tolist()}, {"track_id": 9, "box": [30, -8, -1, 4, 1.7, 1.5, 0]}]},
        format="json").json()
    by_track = {t["track_id"]: t for t in res["tracks"]}
    assert by_track[2]["reason"] == "annotated" and by_track[2]["stopped_at"] == 3 and by_track[2]["last_frame"] == 2
    assert "kept" in by_track[2]["message"]
    assert by_track[9]["reason"] == "end" and by_track[9]["carried"] == 4
    assert [len(f["boxes"]) for f in res["frames"]] == [2, 2, 1, 1]
    # a track with a box on the very next frame is not carried at all
    res = c.post(api(a, "frames/2/carry/"), {"method": "guided", "boxes": [
        {"track_id": 2, "box": ref.as_array().tolist()}]}, format="json").json()
    assert res["frames"] == [] and res["tracks"][0]["carried"] == 0 and res["tracks"][0]["reason"] == "annotated"


def test_carry_bad_input_and_caps(scene, settings):
    a = make_assignment(scene)
    c = worker_client(a)
    box = [10, 2, -1, 4, 2, 1.5, 0]
    boxes = [{"track_id": 0, "box": box}]
    error_body(c.post(api(a, "frames/4/carry/"), {"boxes": boxes}, format="json"))  # nothing after the last
    error_body(c.post(api(a, "frames/0/carry/"), {"boxes": boxes, "direction": "backward"}, format="json"))
    body = error_body(c.post(api(a, "frames/0/carry/"), {"boxes": boxes, "colour": "red"}, format="json"))
    assert "colour" in body["errors"]
    error_body(c.post(api(a, "frames/0/carry/"), {"boxes": boxes, "method": "teleport"}, format="json"))
    error_body(c.post(api(a, "frames/0/carry/"), {"boxes": boxes, "max_frames": 0}, format="json"))
    error_body(c.post(api(a, "frames/0/carry/"), {"boxes": [{"track_id": 0, "box": box[:6]}]}, format="json"))
    error_body(c.post(api(a, "frames/0/carry/"), {"boxes": boxes * 2}, format="json"))  # a track twice
    assert c.post(api(a, "frames/9/carry/"), {"boxes": boxes}, format="json").status_code == 404
    # boxes x frames over the cap: refused at once, saying how many frames would pass
    settings.SANE_CARRY_MAX_STEPS = 10
    many = [{"track_id": i, "box": [10 + 5 * i, 2, -1, 4, 2, 1.5, 0]} for i in range(4)]
    started = time.perf_counter()
    body = error_body(c.post(api(a, "frames/0/carry/"), {"method": "guided", "boxes": many}, format="json"))
    assert time.perf_counter() - started < 3.0
    assert "16 box-frames" in body["detail"] and "at most 2 frames" in body["detail"]
    res = c.post(api(a, "frames/0/carry/"), {"method": "copy", "boxes": many, "max_frames": 2}, format="json")
    assert res.status_code == 200 and [f["frame"] for f in res.json()["frames"]] == [1, 2]
    assert c.get(api(a)).json()["limits"]["carry_max_steps"] == 10
    # more boxes than a track request takes
    settings.SANE_CARRY_MAX_STEPS = 100000
    body = error_body(c.post(api(a, "frames/0/carry/"), {"method": "copy", "boxes": [
        {"track_id": i, "box": box} for i in range(201)]}, format="json"))
    assert "200" in body["detail"]


def test_carry_stops_when_the_request_time_runs_out(scene, settings):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    settings.SANE_CARRY_MAX_SECONDS = 0.0  # the first frame is always carried, then the time is out
    res = c.post(api(a, "frames/0/carry/"), {"method": "motion", "boxes": [
        {"track_id": 1, "box": ref.as_array().tolist()}]}, format="json")
    assert res.status_code == 200, res.content
    (track,) = res.json()["tracks"]
    assert track["reason"] == "limit" and track["carried"] == 1 and track["stopped_at"] == 2
    assert "carry again from frame 1" in track["message"]


def test_carry_keeps_off_the_other_tracks_stored_boxes(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    free = c.post(api(a, "frames/0/carry/"), {"method": "guided", "max_frames": 1, "boxes": [
        {"track_id": 1, "box": ref.as_array().tolist()}]}, format="json").json()
    carried = np.array(free["frames"][0]["boxes"][0]["box"])
    assert new_box(c, a, frame=1, box=carried.tolist(), track_id=40).status_code == 201  # another track's box there
    blocked = c.post(api(a, "frames/0/carry/"), {"method": "guided", "max_frames": 1, "boxes": [
        {"track_id": 1, "box": ref.as_array().tolist()}]}, format="json").json()
    if blocked["frames"]:
        assert bev_iou(np.array(blocked["frames"][0]["boxes"][0]["box"]), carried) < 0.9


def test_carry_needs_the_tracker_of_the_configuration(scene):
    for config, refused, allowed in (("baseline", ("motion", "guided"), ("copy",)), ("motion", ("guided",),
                                                                                      ("copy", "motion"))):
        a = make_assignment(scene, tool_config=config, worker=f"w-{config}")
        c = worker_client(a)
        boxes = [{"track_id": 0, "box": [10, 2, -1, 4, 2, 1.5, 0]}]
        for method in refused:
            body = error_body(c.post(api(a, "frames/0/carry/"), {"method": method, "boxes": boxes}, format="json"),
                                403)
            assert config in body["detail"]
        for method in allowed:
            assert c.post(api(a, "frames/0/carry/"), {"method": method, "boxes": boxes, "max_frames": 1},
                          format="json").status_code == 200
    assert not Box.objects.exists()  # nothing is stored by a carry


def test_carry_is_throttled(scene, settings):
    from django.core.cache import cache

    cache.clear()
    settings.SANE_API_RATES = {**settings.SANE_API_RATES, "carry": "1/min"}
    a = make_assignment(scene)
    c = worker_client(a)
    body = {"method": "copy", "boxes": [{"track_id": 0, "box": [10, 2, -1, 4, 2, 1.5, 0]}], "max_frames": 1}
    assert c.post(api(a, "frames/0/carry/"), body, format="json").status_code == 200
    res = c.post(api(a, "frames/0/carry/"), body, format="json")
    assert res.status_code == 429 and "Retry-After" in res and res.json()["detail"]
    cache.clear()


def test_a_track_with_no_points_stops_at_once_and_says_why(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    floating = [ref.x + 5.0, ref.y + 12.0, ref.z + 15.0, 4.0, 1.8, 1.5, 0.0]  # in the air: no points in it
    res = c.post(api(a, "frames/0/carry/"), {"method": "guided", "boxes": [
        {"track_id": 1, "box": ref.as_array().tolist()}, {"track_id": 2, "box": floating}]}, format="json")
    assert res.status_code == 200, res.content
    by_track = {t["track_id"]: t for t in res.json()["tracks"]}
    gone = by_track[2]
    assert gone["reason"] == "left" and gone["carried"] == 0 and gone["last_frame"] is None
    assert gone["stopped_at"] == 1 and gone["message"].startswith("stopped at frame 1: only")
    assert by_track[1]["carried"] >= 2
    assert all(b["track_id"] == 1 for f in res.json()["frames"] for b in f["boxes"])
