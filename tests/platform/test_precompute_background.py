"""With no broker (the embedded default) the admin action and ``manage.py precompute`` return at once:
the jobs run in the background while the scene shows queued/running, and end ready."""

from __future__ import annotations

import threading
import time

import pytest
from django.core.management import call_command
from django.urls import reverse

from tasks import jobs
from tasks.actions import precompute
from tasks.models import PrecomputeRun, Project, Scene
from tests.platform.fixtures import media_dir  # noqa: F401


def _wait_for(scene_id, status, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        scene = Scene.objects.get(pk=scene_id)
        if scene.status in (status, Scene.Status.FAILED):
            return scene
        time.sleep(0.2)
    raise AssertionError(f"scene {scene_id} not {status} after {timeout} s: {Scene.objects.get(pk=scene_id).status}")


@pytest.mark.django_db(transaction=True)  # the background thread has its own connection: rows must be committed
def test_admin_action_returns_before_the_scene_is_ready(admin_client, media_dir, monkeypatch):
    project = Project.objects.create(name="p", frames_per_task=2)
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2", verbosity=0)
    scene = Scene.objects.get(project=project)
    release, started = threading.Event(), threading.Event()
    original = precompute.precompute_frame

    def held_frame(frame_id, version):
        started.set()
        assert release.wait(timeout=120), "the test never released the frame job"
        return original(frame_id, version)

    monkeypatch.setattr(precompute, "precompute_frame", held_frame)
    url = reverse("admin:tasks_scene_changelist")
    res = admin_client.post(url, {"action": "precompute", "_selected_action": [scene.pk]}, follow=True)
    assert res.status_code == 200 and b"running in the background" in res.content
    # the action has returned while the frame job is still held: the scene is not ready yet
    assert started.wait(timeout=60)
    scene.refresh_from_db()
    assert scene.status in (Scene.Status.QUEUED, Scene.Status.RUNNING) and scene.progress < 1.0
    assert not PrecomputeRun.objects.filter(scene=scene).exists()
    assert scene.get_status_display().encode() in admin_client.get(url).content  # the list shows it as it goes
    release.set()
    scene = _wait_for(scene.pk, Scene.Status.READY)
    assert scene.status == Scene.Status.READY and scene.progress == 1.0
    assert PrecomputeRun.objects.filter(scene=scene, step=precompute.FRAME_STEP).count() == scene.frame_count


@pytest.mark.django_db(transaction=True)
def test_a_failing_background_precompute_shows_on_the_scene(admin_client, media_dir, monkeypatch):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "1", verbosity=0)
    scene = Scene.objects.get()

    def broken(frame_id, version):
        raise RuntimeError("no segmenter")

    monkeypatch.setattr(precompute, "precompute_frame", broken)
    admin_client.post(reverse("admin:tasks_scene_changelist"), {"action": "precompute", "_selected_action": [scene.pk]})
    scene = _wait_for(scene.pk, Scene.Status.READY)
    assert scene.status == Scene.Status.FAILED and "no segmenter" in scene.status_message


@pytest.mark.django_db
def test_command_without_wait_detaches_a_waiting_process(media_dir, monkeypatch, capsys):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2", verbosity=0)
    scene = Scene.objects.get()
    launched = []
    monkeypatch.setattr(jobs.subprocess, "Popen", lambda argv, **kw: launched.append((argv, kw)))
    call_command("precompute", "--scene", str(scene.pk))
    assert "runs in the background" in capsys.readouterr().out
    scene.refresh_from_db()
    assert scene.status == Scene.Status.QUEUED and not PrecomputeRun.objects.exists()  # returned at once
    [(argv, kw)] = launched
    assert argv[1].endswith("manage.py") and argv[2:] == ["precompute", "--scene", str(scene.pk), "--wait"]
    assert kw["start_new_session"]
    # what the detached process runs: the same command with --wait, which ends ready
    call_command(*argv[2:])
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY and scene.progress == 1.0
