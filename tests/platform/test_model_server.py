"""Bring your own detector (issue 31): a project's model server gives the automatic proposals.

The reference server (``python -m sane.serve``) runs as a real process on 127.0.0.1; the failures
come from a misbehaving server in a thread. Nothing a failing server answered is stored."""

from __future__ import annotations

import logging
import socket
import time

import numpy as np
import pytest
from django.core.management import call_command

from sane import proposals
from tasks.actions import precompute
from tasks.actions.frames import load_frame_points
from tasks.actions.model_servers import check_server, server_version
from tasks.actions.sensor import scene_sensor
from tasks.jobs import run_precompute_here, start_precompute
from tasks.models import ModelServer, PrecomputeRun, Project, Proposal, Scene
from tests.platform.fixtures import media_dir, stored_files  # noqa: F401
from tests.platform.model_server import bad_server, reference_server

TOKEN = "s3cret-token-31"


def _kitti_0006(tmp_path, tracking):
    root = tmp_path / "kitti" / "training"
    for sub, name in (("velodyne", "0006"), ("label_02", "0006.txt"), ("calib", "0006.txt"), ("oxts", "0006.txt")):
        (root / sub).mkdir(parents=True)
        (root / sub / name).symlink_to(tracking / "training" / sub / name)
    call_command("import_scenes", "--project", "kitti", str(root), verbosity=0)
    return Scene.objects.get()


def _facts(scene, kind=Proposal.Kind.AUTO):
    return sorted((p.frame.index, p.ordinal, p.class_name, p.score, p.point_count, p.model_name, p.model_version,
                   tuple(p.as_array())) for p in Proposal.objects.filter(frame__scene=scene, kind=kind)
                  .select_related("frame"))


@pytest.mark.django_db
def test_a_kitti_scene_precomputed_through_the_reference_server(media_dir, tmp_path, kitti_tracking_dir, caplog,
                                                                 admin_client):
    scene = _kitti_0006(tmp_path, kitti_tracking_dir)
    caplog.set_level(logging.DEBUG)
    with reference_server("--token", TOKEN) as url:
        server = ModelServer.objects.create(project=scene.project, name="team-detector", url=url, token=TOKEN,
                                            classes=["Car", "Van", "Pedestrian", "Cyclist"])
        found = check_server(server)
        assert server.status == ModelServer.Status.UP and "test frame" in found
        assert server.server_model_version == proposals.proposer_version("ce")  # what the server runs
        version = precompute.model_version(scene.project)
        assert version == server_version(server) and version != precompute.model_version(None)
        start_precompute(scene)
        scene.refresh_from_db()
        assert scene.status == Scene.Status.READY, scene.status_message
        auto = _facts(scene)
        assert auto and {(f[5], f[6]) for f in auto} == {("team-detector", version)}
        # the same boxes, classes, scores and point counts as the platform's own proposals in-process
        for frame in scene.frames.order_by("index"):
            here = proposals.propose_frame(load_frame_points(frame), scorer=proposals.get_scorer("ce"),
                                           sensor=scene_sensor(scene))
            keep = [i for i, c in enumerate(here.classes) if c in server.classes]
            mine = [f for f in auto if f[0] == frame.index]
            assert [f[2] for f in mine] == [here.classes[i] for i in keep]
            np.testing.assert_allclose([f[7] for f in mine], here.boxes[keep].reshape(-1, 7), atol=1e-9)
            np.testing.assert_allclose([f[3] for f in mine], here.scores[keep], atol=1e-12)
            assert [f[4] for f in mine] == here.point_counts[keep].tolist()
        # the whole-track pipeline ran on the server's boxes: tracks linked, track proposals refined
        assert all(p.track_key is not None for p in Proposal.objects.filter(frame__scene=scene, kind="auto"))
        assert Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version).exists()
        before = (_facts(scene), _facts(scene, Proposal.Kind.TRACK), sorted(PrecomputeRun.objects.values_list("pk")))
        start_precompute(scene)  # run twice: nothing changes, the server is not asked again
        assert (_facts(scene), _facts(scene, Proposal.Kind.TRACK),
                sorted(PrecomputeRun.objects.values_list("pk"))) == before
    # the tool's answer names the source
    from tasks.actions.annotation.engine import frame_proposals
    from tests.platform.test_api import make_assignment

    answer = frame_proposals(make_assignment(scene, end=1), 0)
    assert answer and {p["source"] for p in answer if p["kind"] == "auto"} == {"team-detector"}
    # the token: in no log line, not on the admin's pages
    assert not [r for r in caplog.records if TOKEN in r.getMessage()]
    for page in ("/admin/tasks/modelserver/", f"/admin/tasks/modelserver/{server.pk}/change/"):
        html = admin_client.get(page).content.decode()
        assert "team-detector" in html and TOKEN not in html


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.django_db
def test_every_failure_shows_its_status_and_stores_nothing(media_dir):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2", verbosity=0)
    scene = Scene.objects.get()
    files = sorted(map(str, stored_files(media_dir)))
    cases = [("down", "down", "cannot reach"), ("slow", "timeout", "did not answer within"),
             ("500", "error", "HTTP 500"), ("html", "refused", "not application/json"),
             ("shape", "refused", "list of 7 numbers"), ("nan", "refused", "NaN"),
             ("km", "refused", "not an object's"), ("huge", "refused", "more than")]
    with bad_server() as (url, app):
        for mode, status, reason in cases:
            where = f"http://127.0.0.1:{_free_port()}" if mode == "down" else url
            ModelServer.objects.filter(project=scene.project).delete()
            server = ModelServer.objects.create(project=scene.project, name=f"bad-{mode}", url=where,
                                                timeout_seconds=0.5, retries=1, server_model_version="bad-1")
            app.mode = mode
            run_precompute_here(scene.pk)
            scene.refresh_from_db()
            server.refresh_from_db()
            assert scene.status == Scene.Status.FAILED, mode
            assert f"model server 'bad-{mode}'" in scene.status_message and reason in scene.status_message, \
                (mode, scene.status_message)
            assert server.status == status and reason in server.status_message, (mode, server.status_message)
            assert not Proposal.objects.exists() and not PrecomputeRun.objects.exists(), mode
            assert sorted(map(str, stored_files(media_dir))) == files, mode  # no segmentation, no context
        app.mode = "good"
        run_precompute_here(scene.pk)
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY
    rows = Proposal.objects.filter(kind="auto")
    assert rows.count() == 2  # one box per frame, named by the server that gave it
    assert {r.model_name for r in rows} == {"bad-huge"}
    assert ModelServer.objects.get().status == ModelServer.Status.UP


@pytest.mark.django_db
def test_the_admin_registers_checks_and_keeps_the_token_hidden(media_dir, admin_client):
    project = Project.objects.create(name="p")
    with bad_server() as (url, app):
        form = {"project": project.pk, "name": "mine", "url": url, "token": TOKEN, "classes": '["Car"]',
                "score_threshold": "0.2", "enabled": "on", "timeout_seconds": "5", "retries": "0",
                "max_concurrent": "2"}
        assert admin_client.post("/admin/tasks/modelserver/add/", form).status_code == 302
        server = ModelServer.objects.get()
        assert server.token == TOKEN and server.classes == ["Car"]
        change = f"/admin/tasks/modelserver/{server.pk}/change/"
        check = {"action": "check_servers", "_selected_action": [server.pk]}
        assert TOKEN not in admin_client.get(change).content.decode()
        assert "proposals from model server mine" in admin_client.get("/admin/tasks/project/").content.decode()
        admin_client.post(change, {**form, "token": "", "score_threshold": "0.3"})  # empty keeps the token
        server.refresh_from_db()
        assert server.token == TOKEN and server.score_threshold == 0.3
        bad = admin_client.post(change, {**form, "classes": '["Tree"]'})
        assert b"not in the project&#x27;s ontology" in bad.content
        done = admin_client.post("/admin/tasks/modelserver/", check, follow=True)
        server.refresh_from_db()
        assert server.status == ModelServer.Status.UP and server.server_model_version == "bad-1"
        assert "health UP, model bad-1" in done.content.decode() and "a new model version" in done.content.decode()
    done = admin_client.post("/admin/tasks/modelserver/", check, follow=True)
    server.refresh_from_db()
    assert server.status == ModelServer.Status.DOWN and "cannot reach" in done.content.decode()
    assert TOKEN not in done.content.decode()


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)
def test_a_real_worker_shows_a_down_server_on_the_scene(media_dir, celery_worker_factory, client_app):
    """Through the broker and a real Celery worker: the frame jobs fail, the chord's error callback
    marks the scene failed with the server's reason, the server's row says down, nothing is stored."""
    from celery import chord

    from tests.platform.fixtures import worker_database_url

    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2", verbosity=0)
    scene = Scene.objects.get()
    server = ModelServer.objects.create(project=scene.project, name="gone", url=f"http://127.0.0.1:{_free_port()}",
                                        timeout_seconds=1, retries=1, server_model_version="v1")
    files = sorted(map(str, stored_files(media_dir)))
    celery_worker_factory(env={"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir)})
    version = precompute.model_version(scene.project)
    header = [client_app.signature("tasks.precompute_frame", args=(fid, version)).set(immutable=True)
              for fid in scene.frames.values_list("pk", flat=True)]
    body = client_app.signature("tasks.precompute_tracks", args=(scene.pk, version))
    chord(header, app=client_app)(body.on_error(client_app.signature("tasks.precompute_failed",
                                                                     kwargs={"scene_id": scene.pk})))
    deadline = time.monotonic() + 120
    while Scene.objects.get(pk=scene.pk).status != Scene.Status.FAILED and time.monotonic() < deadline:
        time.sleep(0.3)
    scene.refresh_from_db()
    server.refresh_from_db()
    assert scene.status == Scene.Status.FAILED and "model server 'gone'" in scene.status_message
    assert "cannot reach" in scene.status_message and "2 tries" in scene.status_message
    assert server.status == ModelServer.Status.DOWN and "cannot reach" in server.status_message
    assert not Proposal.objects.exists() and not PrecomputeRun.objects.exists()
    assert sorted(map(str, stored_files(media_dir))) == files
