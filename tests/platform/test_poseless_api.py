"""A scene without ego poses over the API: tracking, carries, interpolation, the track's size and a
one-click in a sequence work in the sensor frame and say so (``"frame": "sensor"``), as the
assignment does (``motion_frame``); a scene with poses says ``"world"``. On the synthetic street with
its poses stripped, and on the first frames of the real aiMotive sequence when it is there."""

from __future__ import annotations

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.actions import annotation as act
from tasks.models import AnnotationEvent, ReferenceBox
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.poseless import FRAMES, SOURCES, carry_tracks, import_poseless
from tests.platform.test_api import (  # noqa: F401
    api,
    api_sequence,
    first_car,
    make_assignment,
    new_box,
    scene,
    simulated_click,
    worker_client,
)

pytestmark = pytest.mark.django_db


@pytest.fixture(params=SOURCES)
def poseless(request, media_dir):  # noqa: F811
    act.clear_context_cache()
    return import_poseless("poseless", request.param)


def _ref(scene, track_id, index):
    return ReferenceBox.objects.get(frame__scene=scene, frame__index=index, track_id=track_id)


def test_the_assignment_says_where_its_scene_is_tracked(scene, poseless):  # noqa: F811
    assert not poseless.has_poses and scene.has_poses
    for row, frame in ((poseless, "sensor"), (scene, "world")):
        a = make_assignment(row, worker=f"w-{frame}")
        assert worker_client(a).get(api(a)).json()["motion_frame"] == frame


def test_track_and_carry_run_in_the_sensor_frame_and_say_so(poseless):
    a = make_assignment(poseless)
    c = worker_client(a)
    refs = carry_tracks(poseless)
    assert refs
    boxes = [{"track_id": r.track_id, "box": r.as_array().tolist()} for r in refs]
    for method in ("copy", "motion", "guided"):
        body = c.post(api(a, "frames/0/track/"), {"method": method, "boxes": boxes}, format="json").json()
        assert body["frame"] == "sensor" and body["to_frame"] == 1, body
    # guided: the carried boxes land on their objects on frame 1
    for b in body["boxes"]:
        assert bev_iou(np.array(b["box"]), _ref(poseless, b["track_id"], 1).as_array()) >= 0.5
    assert AnnotationEvent.objects.filter(assignment=a, kind="track").latest("pk").data["frame"] == "sensor"

    res = c.post(api(a, "frames/0/carry/"), {"method": "guided", "boxes": boxes}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["frame"] == "sensor"
    made = [(f["frame"], b) for f in body["frames"] for b in f["boxes"]]
    # every track but one on to the end (with no history and no pose, the first step expects an object
    # to keep its place beside the driving ego: one that moves may stop there, "unsure", and says so)
    assert sum(t["reason"] == "end" and t["carried"] == FRAMES - 1 for t in body["tracks"]) >= len(refs) - 1, body
    assert made
    ious = [bev_iou(np.array(b["box"]), _ref(poseless, b["track_id"], i).as_array()) for i, b in made]
    assert min(ious) >= 0.5, np.round(ious, 3)
    assert AnnotationEvent.objects.filter(assignment=a, kind="carry").latest("pk").data["frame"] == "sensor"


def test_interpolation_and_track_size_run_in_the_sensor_frame_and_say_so(poseless):
    a = make_assignment(poseless)
    c = worker_client(a)
    (ref,) = carry_tracks(poseless, n=1)
    last = _ref(poseless, ref.track_id, FRAMES - 1)
    for method in ("motion", "guided"):
        res = c.post(api(a, "frames/0/interpolate/"), {"track_id": 3, "to_frame": FRAMES - 1, "method": method,
                                                       "box": ref.as_array().tolist(),
                                                       "to_box": last.as_array().tolist()}, format="json")
        assert res.status_code == 200, res.content
        body = res.json()
        assert body["frame"] == "sensor" and [b["frame"] for b in body["boxes"]] == list(range(1, FRAMES - 1))
        for b in body["boxes"]:
            assert bev_iou(np.array(b["box"]), _ref(poseless, ref.track_id, b["frame"]).as_array()) >= 0.5
    boxes = [{"frame": i, "box": _ref(poseless, ref.track_id, i).as_array().tolist()} for i in range(FRAMES)]
    body = c.post(api(a, "track-size/"), {"boxes": boxes}, format="json").json()
    assert body["frame"] == "sensor" and len(body["boxes"]) == FRAMES


def test_a_scene_with_poses_says_world(scene):  # noqa: F811
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    boxes = [{"track_id": 4, "box": ref.as_array().tolist()}]
    assert c.post(api(a, "frames/0/track/"), {"boxes": boxes}, format="json").json()["frame"] == "world"
    body = c.post(api(a, "frames/0/carry/"), {"method": "motion", "boxes": boxes, "max_frames": 2},
                  format="json").json()
    assert body["frame"] == "world"
    last = ReferenceBox.objects.get(frame__scene=scene, frame__index=2, track_id=ref.track_id)
    body = c.post(api(a, "frames/0/interpolate/"), {"track_id": 4, "to_frame": 2, "method": "motion",
                                                   "box": ref.as_array().tolist(),
                                                   "to_box": last.as_array().tolist()}, format="json").json()
    assert body["frame"] == "world"


def test_one_click_in_a_pose_less_sequence_takes_the_front_in_the_sensor_frame(poseless):
    """A scene where only some frames have a pose runs wholly in the sensor frame: the one-click's
    track front never reads the missing pose as the identity next to a turned one."""
    frames = list(poseless.frames.order_by("index"))
    turned = np.diag([-1.0, -1.0, 1.0, 1.0])  # a pose that turns the frame by 180 degrees
    for f in frames[1:]:
        f.pose = turned.tolist()
        f.save(update_fields=["pose"])
    poseless.refresh_from_db()
    assert not poseless.has_poses  # frame 0 has none: the scene has no poses
    a = make_assignment(poseless)
    c = worker_client(a)
    (ref,) = carry_tracks(poseless, n=1)
    click = simulated_click(frames[0], ref)
    alone = c.post(api(a, "frames/0/oneclick/"), {"click": click}, format="json").json()
    assert alone["ok"] and alone["track_front"] is None
    # the track's box on frame 1 faces the way the one-click's does, in the sensor frame
    assert new_box(c, a, frame=1, box=alone["box"], track_id=11).status_code == 201
    body = c.post(api(a, "frames/0/oneclick/"), {"click": click, "track_id": 11}, format="json").json()
    assert body["track_front"] == "kept" and np.cos(body["box"][6] - alone["box"][6]) > 0.9, body
    assert body["frame"] == "sensor" and alone["frame"] is None


def test_the_admin_and_review_scene_pages_say_where_a_scene_is_tracked(scene, poseless, admin_client):  # noqa: F811
    from django.urls import reverse

    from tasks.models import AnnotationTask

    for row, words, note in ((poseless, "sensor frame: no ego poses", True),
                             (scene, "world frame: every frame", False)):
        page = admin_client.get(reverse("admin:tasks_scene_change", args=[row.pk])).content.decode()
        assert "Tracked in" in page and words in page
        task = AnnotationTask.objects.create(scene=row, frame_start=0, frame_end=2)
        review = admin_client.get(reverse("review:task", args=[task.pk])).content.decode()
        assert ('id="pose-note"' in review) is note
        if note:
            assert "No ego poses" in review and "sensor frame" in review
