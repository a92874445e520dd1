"""The annotation API on a 5-frame scene (KITTI tracking sequence 0006 where the real data is, else a
synthetic one): versioned boxes, autosave batches, one-click, re-fit, tracking, settings per worker,
events and time per object, submit, the binary points payload."""

from __future__ import annotations

import uuid
from datetime import timedelta

import numpy as np
import pytest
from django.utils import timezone
from rest_framework.test import APIClient

from sane.boxes import points_in_box
from sane.iou import bev_iou
from sane.payload import decode_payload
from tasks.actions import annotation as act
from tasks.actions.frames import load_frame_points
from tasks.models import AnnotationEvent, AnnotationTask, Assignment, Box, Proposal, ReferenceBox, Scene
from tests.platform.fixtures import SYNTHETIC, import_test_scenes, media_dir  # noqa: F401
from workers.models import Worker

pytestmark = pytest.mark.django_db

SEQUENCE = "0006"  # 5 frames, two cars
FRAMES = 5  # of the scene, real or synthetic


# --- shared fixtures and helpers (test_api_access.py imports them) ----------------------------------

@pytest.fixture(scope="session")
def api_sequence(scene_source, tmp_path_factory):
    """A KITTI tracking folder holding only sequence 0006 (links to the shared data, never copies), or
    ``SYNTHETIC`` where the scenes are synthetic."""
    if scene_source == SYNTHETIC:
        return SYNTHETIC
    root = tmp_path_factory.mktemp("kitti-0006") / "training"
    for sub, name in (("velodyne", SEQUENCE), ("label_02", f"{SEQUENCE}.txt"), ("calib", f"{SEQUENCE}.txt"),
                      ("oxts", f"{SEQUENCE}.txt")):
        (root / sub).mkdir(parents=True)
        (root / sub / name).symlink_to(scene_source / "training" / sub / name)
    return root


@pytest.fixture
def scene(api_sequence, media_dir):
    act.clear_context_cache()
    import_test_scenes(api_sequence, "p", frames=FRAMES)
    row = Scene.objects.get()
    assert row.frame_count == FRAMES and row.has_poses
    return row


def make_assignment(scene, start=0, end=4, worker="w1", tool_config="all", user=None, gold=(1,)):
    task, _ = AnnotationTask.objects.get_or_create(scene=scene, frame_start=start, frame_end=end,
                                                   defaults={"gold_frames": list(gold)})
    row = Worker.objects.get_or_create(backend="builtin", external_id=worker)[0] if worker else None
    return Assignment.objects.create(task=task, annotator=row.annotator if row else None, user=user,
                                     tool_config=tool_config)


def capability(assignment) -> str:
    from workers.links import sign_token

    return sign_token(assignment.token)


def worker_client(assignment) -> APIClient:
    client = APIClient()
    client.credentials(HTTP_X_SANE_CAPABILITY=capability(assignment))
    return client


def api(assignment, path="") -> str:
    return f"/api/assignments/{assignment.pk}/{path}"


def simulated_click(frame, ref) -> list[float]:
    """The benchmark's click: the point in the box, above its bottom + 0.3 m, nearest its centre in BEV."""
    points = load_frame_points(frame)[:, :3].astype(np.float64)
    box = ref.as_array()
    inside = points_in_box(points, box) & (points[:, 2] > box[2] - box[5] / 2 + 0.3)
    candidates = points[inside]
    best = candidates[np.argmin(np.hypot(*(candidates[:, :2] - box[:2]).T))]
    return [float(v) for v in best]


def first_car(scene, index=0):
    """Frame ``index`` and its best-seen reference car: the one with the most points of those also in the next
    frame (KITTI 0006's car in front; on a synthetic street, all around, the nearest well-seen one)."""
    frame = scene.frames.get(index=index)
    cars = list(ReferenceBox.objects.filter(frame=frame, class_name="Car").order_by("id"))
    following = set(ReferenceBox.objects.filter(frame__scene=scene, frame__index=index + 1)
                    .values_list("track_id", flat=True))
    cars = [r for r in cars if r.track_id in following] or cars
    points = load_frame_points(frame)[:, :3].astype(np.float64)
    return frame, max(cars, key=lambda r: int(points_in_box(points, r.as_array()).sum()))


def reference_box(scene, track_id, index):
    """The reference box of a track on a frame of the scene."""
    return ReferenceBox.objects.get(frame__scene=scene, frame__index=index, track_id=track_id)


def error_body(res, status=400):
    """The JSON error of a refused request (``{"detail": ...}``), after checking its status."""
    assert res.status_code == status, res.content
    body = res.json()
    assert isinstance(body["detail"], str) and body["detail"]
    return body


def new_box(client, assignment, frame=0, box=(10, 2, -0.9, 4, 1.7, 1.5, 0.3), **extra):
    body = {"frame": frame, "class_name": "Car", "box": list(box), **extra}
    return client.post(api(assignment, "boxes/"), body, format="json")


# --- boxes ---------------------------------------------------------------------------------------

def test_box_create_is_idempotent_and_updates_are_versioned(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    uid = str(uuid.uuid4())
    first = new_box(c, a, uid=uid)
    assert first.status_code == 201 and first.json()["version"] == 1 and first.json()["track_id"] == 0
    again = new_box(c, a, uid=uid)  # the browser resent it: the answer was lost
    assert again.status_code == 200 and Box.objects.count() == 1
    other = new_box(c, a, uid=uid, box=[1, 1, -1, 4, 2, 1.5, 0])
    assert other.status_code == 409 and "already exists" in other.json()["detail"]

    moved = c.patch(api(a, f"boxes/{uid}/"), {"version": 1, "box": [11, 2, -0.9, 4, 1.7, 1.5, 0.3]}, format="json")
    assert moved.status_code == 200 and moved.json()["version"] == 2
    retried = c.patch(api(a, f"boxes/{uid}/"), {"version": 1, "box": [11, 2, -0.9, 4, 1.7, 1.5, 0.3]}, format="json")
    assert retried.status_code == 200 and retried.json()["version"] == 2  # our own write, not a conflict
    stale = c.patch(api(a, f"boxes/{uid}/"), {"version": 1, "box": [15, 2, -0.9, 4, 1.7, 1.5, 0.3]}, format="json")
    assert stale.status_code == 409
    assert "changed elsewhere" in stale.json()["detail"] and stale.json()["current"]["version"] == 2
    assert Box.objects.get().x == pytest.approx(11)  # the stale write overwrote nothing

    gone = c.delete(api(a, f"boxes/{uid}/") + "?version=2")
    assert gone.status_code == 200 and gone.json()["deleted"]
    assert c.get(api(a, "boxes/")).json() == []
    back = c.patch(api(a, f"boxes/{uid}/"), {"version": 3, "deleted": False}, format="json")  # undo
    assert back.status_code == 200 and not back.json()["deleted"] and back.json()["version"] == 4
    assert [b["uid"] for b in c.get(api(a, "boxes/?frame=0")).json()] == [uid]


def test_box_rules_track_clash_lock_and_validation(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    b1 = new_box(c, a).json()
    clash = new_box(c, a, track_id=b1["track_id"])
    assert clash.status_code == 409 and "already has a box" in clash.json()["detail"]
    assert new_box(c, a, frame=1, track_id=b1["track_id"]).status_code == 201  # same track, next frame
    locked = c.patch(api(a, f"boxes/{b1['uid']}/"), {"version": 1, "locked": True}, format="json").json()
    refused = c.patch(api(a, f"boxes/{b1['uid']}/"), {"version": locked["version"], "box": [0, 0, 0, 4, 2, 1.5, 0]},
                      format="json")
    assert refused.status_code == 400 and "locked" in refused.json()["detail"]
    unlock_and_move = c.patch(api(a, f"boxes/{b1['uid']}/"), {"version": locked["version"], "locked": False,
                                                            "box": [0, 0, 0, 4, 2, 1.5, 0]}, format="json")
    assert unlock_and_move.status_code == 200
    assert new_box(c, a, class_name="Spaceship").status_code == 400
    assert new_box(c, a, box=[0, 0, 0, -1, 2, 1, 0]).status_code == 400
    assert new_box(c, a, box=[0, 0, 0, 1, 2]).status_code == 400
    assert new_box(c, a, frame=7).status_code == 404  # outside the assignment's frames
    wrapped = new_box(c, a, box=[5, 5, -1, 4, 2, 1.5, 4.0]).json()
    assert -np.pi <= wrapped["box"][6] < np.pi


def test_sync_batch_applies_in_order_and_stops_a_refused_box(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    u1, u2 = str(uuid.uuid4()), str(uuid.uuid4())
    state = {"frame": 0, "track_id": 5, "class_name": "Car", "source": "manual", "box": [10, 2, -1, 4, 2, 1.5, 0]}
    ev = {"uid": "e1", "kind": "frame_view", "frame": 0, "client_time": timezone.now().isoformat()}
    ops = [
        {"id": "1", "op": "create", "uid": u1, "state": state},
        {"id": "2", "op": "update", "uid": u1, "base": 1, "state": {"box": [11, 2, -1, 4, 2, 1.5, 0]}},
        {"id": "3", "op": "create", "uid": u2, "state": {**state, "class_name": "Nope"}},
        {"id": "4", "op": "update", "uid": u2, "base": 1, "state": {"locked": True}},
        {"id": "5", "op": "update", "uid": u1, "base": 2, "state": {"locked": True}},
    ]
    res = c.post(api(a, "sync/"), {"ops": ops, "events": [ev]}, format="json").json()
    assert [r["status"] for r in res["results"]] == [201, 200, 400, 409, 200]
    assert "skipped" in res["results"][3]["detail"]
    assert res["events_stored"] == 1
    row = Box.objects.get(uid=u1)
    assert row.version == 3 and row.locked and row.x == pytest.approx(11)
    # the whole batch resent (its answer was lost): every stored write is answered from what is stored
    again = c.post(api(a, "sync/"), {"ops": ops, "events": [ev]}, format="json").json()
    assert [r["status"] for r in again["results"]] == [200, 200, 400, 409, 200]
    assert all(r["box"]["version"] == 3 for r in again["results"] if r["status"] == 200)
    assert Box.objects.get(uid=u1).version == 3 and Box.objects.count() == 1
    assert again["events_stored"] == 0 and AnnotationEvent.objects.filter(uid="e1").count() == 1
    a.refresh_from_db()
    assert a.visited_frames == [0] and a.last_frame == 0
    # a malformed event is refused on its own (the browser drops it); the write beside it is stored
    u3 = str(uuid.uuid4())
    bad = c.post(api(a, "sync/"), {"ops": [{"id": "6", "op": "create", "uid": u3, "state": state | {"track_id": 9}}],
                                   "events": [{"kind": "frame_view", "frame": 99}]}, format="json")
    assert bad.status_code == 200 and Box.objects.filter(uid=u3).exists()
    refused = bad.json()["events_refused"]
    assert [r["index"] for r in refused] == [0] and refused[0]["status"] == 400 and "frame" in refused[0]["detail"]


# --- the engine through the API -------------------------------------------------------------------

def test_one_click_on_a_real_car(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    frame, ref = first_car(scene)
    res = c.post(api(a, "frames/0/oneclick/"), {"click": simulated_click(frame, ref)}, format="json")
    assert res.status_code == 200, res.content
    body = res.json()
    assert body["ok"] and body["class_name"] in ("Car", "Van") and body["point_count"] > 20
    assert bev_iou(np.array(body["box"]), ref.as_array()) >= 0.5
    assert not body["context_cached"]
    second = c.post(api(a, "frames/0/oneclick/"), {"click": simulated_click(frame, ref)}, format="json").json()
    assert second["context_cached"]  # the frame context is built once
    sky = c.post(api(a, "frames/0/oneclick/"), {"click": [5.0, 40.0, 30.0]}, format="json").json()
    assert not sky["ok"] and sky["reason"] and sky["box"] is None
    bad = c.post(api(a, "frames/0/oneclick/"), {"click": [1, 2]}, format="json")
    assert bad.status_code == 400
    typo = c.post(api(a, "frames/0/oneclick/"), {"click": [1, 2, 3], "params": {"radiuz": 1}}, format="json")
    assert typo.status_code == 400 and "radiuz" in typo.json()["detail"]


def test_refit_and_estimate_height_pull_a_sloppy_box_onto_the_car(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    frame, ref = first_car(scene)
    truth = ref.as_array()
    sloppy = truth + np.array([0.4, -0.3, 0.5, 0.6, 0.3, 0.8, 0.1])
    body = c.post(api(a, "frames/0/refit/"), {"box": sloppy.tolist(), "class_name": "Car"}, format="json").json()
    fitted = body["box"]
    assert bev_iou(np.array(fitted), truth) > bev_iou(sloppy, truth)
    assert body["kept"] == "refit" and body["refit"] == fitted and body["reason"]
    assert body["points"]["total"] >= body["points"]["refit"] >= body["points"]["original"]
    tall = truth.copy()
    tall[2] += 1.0
    tall[5] += 1.5
    h = np.array(c.post(api(a, "frames/0/estimate-height/"), {"box": tall.tolist()}, format="json").json()["box"])
    np.testing.assert_allclose(h[[0, 1, 3, 4, 6]], tall[[0, 1, 3, 4, 6]])  # the footprint is kept
    assert abs((h[2] - h[5] / 2) - (truth[2] - truth[5] / 2)) < 0.3  # bottom back on the ground
    assert abs(h[5] - truth[5]) < 0.4


def test_refit_that_would_fit_worse_keeps_the_box_and_says_so(scene, monkeypatch):
    import sane.oneclick.refit as refit

    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene)
    truth = ref.as_array()
    off = truth.copy()
    off[0] += 3.0  # a re-fit that slid onto the empty road beside the car
    monkeypatch.setattr(refit, "fit_box_to_points", lambda *args, **kw: off.copy())
    body = c.post(api(a, "frames/0/refit/"), {"box": truth.tolist(), "class_name": "Car"}, format="json").json()
    assert body["kept"] == "original" and "fewer" in body["reason"]
    np.testing.assert_allclose(body["box"], truth, atol=1e-9)
    np.testing.assert_allclose(body["refit"], off, atol=1e-9)
    assert body["points"]["original"] > body["points"]["refit"]


def test_track_to_next_frame_with_each_tracker(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    _, ref = first_car(scene, 0)
    nxt = ReferenceBox.objects.filter(frame__index=1, track_id=ref.track_id).first()
    boxes = [{"track_id": 3, "box": ref.as_array().tolist()}]
    out = {}
    for method in ("copy", "motion", "guided"):
        res = c.post(api(a, "frames/0/track/"), {"method": method, "boxes": boxes}, format="json")
        assert res.status_code == 200, res.content
        body = res.json()
        assert body["to_frame"] == 1 and [b["track_id"] for b in body["boxes"]] == [3]
        out[method] = np.array(body["boxes"][0]["box"])
    np.testing.assert_allclose(out["copy"], ref.as_array())  # copy leaves the box where it was
    assert bev_iou(out["guided"], nxt.as_array()) >= 0.5
    # a box already final in the next frame blocks: the tracker no longer puts the carried box there
    blocker = out["guided"].copy()
    res = c.post(api(a, "frames/0/track/"), {"method": "guided", "boxes": boxes, "obstacles": [blocker.tolist()]},
                 format="json").json()
    assert bev_iou(np.array(res["boxes"][0]["box"]), blocker) < 0.9
    assert c.post(api(a, "frames/4/track/"), {"boxes": boxes}, format="json").status_code == 404  # no frame after
    assert c.post(api(a, "frames/0/track/"), {"method": "teleport", "boxes": boxes}, format="json").status_code == 400


def test_tool_config_switches_tools_off(scene):
    a = make_assignment(scene, tool_config="manual")
    c = worker_client(a)
    info = c.get(api(a)).json()
    assert info["features"] == ["draw"] and info["settings"]["tracker"] == "copy"
    assert c.post(api(a, "frames/0/oneclick/"), {"click": [10, 0, 0]}, format="json").status_code == 403
    boxes = [{"track_id": 0, "box": [10, 2, -1, 4, 2, 1.5, 0]}]
    assert c.post(api(a, "frames/0/track/"), {"method": "guided", "boxes": boxes}, format="json").status_code == 403
    assert c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": boxes}, format="json").status_code == 200
    assert new_box(c, a, source="one_click").status_code == 403
    assert c.get(api(a, "frames/0/proposals/")).status_code == 403


def test_proposals_come_from_precompute(scene):
    from tasks.actions import precompute

    precompute.precompute_frame(scene.frames.get(index=0).pk, precompute.model_version())
    a = make_assignment(scene)
    c = worker_client(a)
    proposals = c.get(api(a, "frames/0/proposals/")).json()
    assert proposals and {"id", "kind", "class_name", "score", "box"} <= set(proposals[0])
    # a learned model scored them: the cars are shown, and it ranks a car above what is no object more
    # often than not (how well it ranks is a quality figure: python -m sane.bench proposals)
    min_score = c.get(api(a)).json()["proposal_min_score"]
    assert min_score == precompute.min_shown_score() > 0
    from sane.iou import bev_iou_matrix

    refs = list(ReferenceBox.objects.filter(frame__index=0, frame__scene=scene))
    iou = bev_iou_matrix(np.array([p["box"] for p in proposals]), np.array([r.as_array() for r in refs]))
    cars = np.array([r.class_name in ("Car", "Van") for r in refs])
    assert cars.any()
    on_a_car, best = iou[:, cars].max(axis=1) > 0.5, iou.max(axis=1)
    scores = np.array([p["score"] for p in proposals])
    # the tool shows a proposal of PROPOSAL_MIN_POINTS points or more (static/annotate/proposals.js):
    # every car it would show scores above the line
    from sane.bench.proposals import SHOWN_MIN_POINTS

    big_enough = np.array([p["point_count"] for p in proposals]) >= SHOWN_MIN_POINTS
    assert (on_a_car & big_enough).any() and np.all(scores[on_a_car & big_enough] >= min_score)
    car, nothing = scores[on_a_car][:, None], scores[best == 0][None, :]
    assert nothing.size and np.mean((car > nothing) + 0.5 * (car == nothing)) > 0.5
    assert "scored by" in Proposal.objects.filter(frame__scene=scene).first().model_name
    # the stored segmentation feeds one-click
    frame, ref = first_car(scene)
    frame.refresh_from_db()
    assert frame.segmentation_file
    res = c.post(api(a, "frames/0/oneclick/"), {"click": simulated_click(frame, ref)}, format="json").json()
    assert res["ok"] and res["diagnostics"].get("segmenter") == "precomputed"


def test_context_cache_keeps_a_few_frames(scene, settings):
    settings.SANE_CONTEXT_CACHE_FRAMES = 2
    act.clear_context_cache()
    for frame in scene.frames.all():
        act.frame_context(frame)
    assert act.cached_frame_count() == 2 == act.context_cache_size()


# --- the points ------------------------------------------------------------------------------------

def test_points_are_binary_payload_with_etag(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    info = c.get(api(a)).json()
    url = info["frames"][0]["points_url"]
    res = c.get(url)
    assert res.status_code == 200 and res["Content-Type"] == "application/octet-stream"
    blob = res.getvalue()  # streamed (FileResponse)
    assert blob[:2] == b"\x1f\x8b"  # the stored gzip bytes, inflated in the browser
    points = decode_payload(blob)
    frame = scene.frames.get(index=0)
    assert points.shape[0] == frame.point_count and int(res["Content-Length"]) == len(blob) == frame.payload_bytes
    np.testing.assert_allclose(points[:, :3], load_frame_points(frame)[:, :3], atol=0.0026)
    again = c.get(url, HTTP_IF_NONE_MATCH=res["ETag"])
    assert again.status_code == 304


# --- settings, events, time per object, submit ---------------------------------------------------------

def test_settings_are_kept_per_worker(scene):
    a = make_assignment(scene, worker="ann")
    c = worker_client(a)
    assert c.get(api(a, "settings/")).json()["tracker"] == "guided"
    res = c.patch(api(a, "settings/"), {"oneclick_radius": 0.7, "tracker": "motion", "point_size": 3}, format="json")
    assert res.status_code == 200 and res.json()["oneclick_radius"] == 0.7
    later = make_assignment(scene, start=0, end=1, worker="ann")  # the same worker's next task
    assert worker_client(later).get(api(later)).json()["settings"]["tracker"] == "motion"
    stranger = make_assignment(scene, start=0, end=1, worker="someone")
    assert worker_client(stranger).get(api(stranger, "settings/")).json()["tracker"] == "guided"
    assert c.patch(api(a, "settings/"), {"point_size": 99}, format="json").status_code == 400
    assert c.patch(api(a, "settings/"), {"tracker": "teleport"}, format="json").status_code == 400
    # the radius reaches the engine
    assert act.oneclick_params(a).radius == pytest.approx(0.7)


def test_time_per_object_excludes_idle_time(scene):
    a = make_assignment(scene)
    t0 = timezone.now() - timedelta(hours=1)

    def at(s):
        return (t0 + timedelta(seconds=s)).isoformat()

    c = worker_client(a)
    uid = str(uuid.uuid4())
    ops = [{"id": "c", "op": "create", "uid": uid, "client_time": at(0),
            "state": {"frame": 0, "class_name": "Car", "source": "one_click", "box": [10, 2, -1, 4, 2, 1.5, 0]}},
           {"id": "e1", "op": "update", "uid": uid, "base": 1, "client_time": at(10),
            "state": {"box": [10.1, 2, -1, 4, 2, 1.5, 0]}}]
    events = [{"uid": "a1", "kind": "activity", "client_time": at(5)},
              {"uid": "b1", "kind": "hidden", "client_time": at(12)},   # tab hidden: away for 5 minutes
              {"uid": "v1", "kind": "visible", "client_time": at(312)},
              {"uid": "a2", "kind": "activity", "client_time": at(314)}]  # then a 10 min pause with the tab open
    c.post(api(a, "sync/"), {"ops": ops, "events": events}, format="json")
    c.post(api(a, "sync/"), {"ops": [{"id": "e2", "op": "update", "uid": uid, "base": 2, "client_time": at(914),
                                      "state": {"box": [10.2, 2, -1, 4, 2, 1.5, 0]}}]}, format="json")
    timing = c.get(api(a, "timing/")).json()
    # 0-12 s active, 12-312 hidden (0), 312-314 active, 314-914 idle (counts 30 s)
    assert timing["per_box"][uid] == pytest.approx(12 + 2 + act.IDLE_AFTER_S)
    assert timing["active_seconds"] == pytest.approx(12 + 2 + act.IDLE_AFTER_S)
    assert timing["objects"] == 1
    assert c.post(api(a, "events/"), {"events": [{"kind": "box_edit"}]}, format="json").status_code == 400


def test_submit_needs_every_frame_then_ends_the_assignment(scene):
    a = make_assignment(scene, start=0, end=2)
    c = worker_client(a)
    assert c.get(api(a)).json()["status"] == "in_progress"
    new_box(c, a)
    c.post(api(a, "events/"), {"events": [{"uid": "f0", "kind": "frame_view", "frame": 0}]}, format="json")
    early = c.post(api(a, "submit/"))
    assert early.status_code == 400 and early.json()["missing"] == [1, 2] and "frame(s) 1, 2" in early.json()["detail"]
    c.post(api(a, "events/"), {"events": [{"kind": "frame_view", "frame": 1}, {"kind": "frame_view", "frame": 2}]},
           format="json")
    done = c.post(api(a, "submit/"))
    assert done.status_code == 200, done.content
    a.refresh_from_db()
    assert a.status == Assignment.Status.SUBMITTED and a.submitted_at is not None and done.json()["boxes"] == 1
    assert a.active_seconds >= 0
    late = new_box(c, a, box=[20, 2, -1, 4, 2, 1.5, 0])
    assert late.status_code == 409 and "can no longer be changed" in late.json()["detail"]
    assert c.post(api(a, "submit/")).status_code == 409
    late_op = {"id": "x", "op": "create", "uid": str(uuid.uuid4()),
               "state": {"frame": 0, "class_name": "Car", "box": [1, 1, -1, 4, 2, 1.5, 0]}}
    synced = c.post(api(a, "sync/"), {"ops": [late_op]}, format="json").json()
    assert synced["results"][0]["closed"]
    assert c.get(api(a)).json()["writable"] is False  # still readable


def test_schema_documents_the_annotation_api(admin_client):
    schema = admin_client.get("/api/schema/").content.decode()
    for path in ("/api/assignments/{id}/boxes/{uid}/", "/api/assignments/{id}/frames/{index}/oneclick/",
                 "/api/assignments/{id}/frames/{index}/track/", "/api/assignments/{id}/sync/",
                 "/api/assignments/{id}/submit/", "/api/assignments/{id}/frames/{index}/points"):
        assert path in schema
    assert "application/octet-stream" in schema and "X-Sane-Capability" in schema
