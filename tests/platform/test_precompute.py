"""Precompute: proposals for every frame, tracks per scene; idempotent; survives a killed worker."""

from __future__ import annotations

import time

import pytest
from django.core.management import call_command

from tasks.actions import precompute
from tasks.jobs import start_precompute
from tasks.models import Frame, PrecomputeRun, Proposal, Scene
from tests.platform.fixtures import import_test_scenes, media_dir, worker_database_url  # noqa: F401


def _import_synthetic(frames=3):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", str(frames),
                 verbosity=0)
    return Scene.objects.get()


@pytest.mark.django_db
def test_eager_precompute_stores_proposals_and_tracks(media_dir, settings):
    scene = _import_synthetic(3)
    start_precompute(scene)  # no broker: runs in-process
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY and scene.progress == 1.0
    auto = Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.AUTO)
    assert auto.count() >= 3
    assert not auto.filter(track_key=None).exists()  # every proposal belongs to a track
    assert all(f.segmentation_file for f in scene.frames.all())
    # running it again recomputes nothing, adds nothing and ends ready (it used to stay queued at 0 %)
    before = (sorted(Proposal.objects.values_list("pk", "track_key")),
              sorted(PrecomputeRun.objects.values_list("pk", "seconds")))
    start_precompute(scene)
    assert (sorted(Proposal.objects.values_list("pk", "track_key")),
            sorted(PrecomputeRun.objects.values_list("pk", "seconds"))) == before
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY and scene.progress == 1.0 and scene.status_message == ""


@pytest.mark.django_db
def test_the_scene_gets_its_track_proposals_once(media_dir):
    """Each linked track refined from all its frames is stored as TRACK proposals (one box per frame
    of the track, the track's confidence as the score); running the step again changes nothing, and
    recomputing it from scratch gives the same rows. The tool's proposals answer keeps them apart."""
    scene = _import_synthetic(4)
    start_precompute(scene)
    version = precompute.model_version()
    rows = Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version)
    assert rows.exists()

    def facts():
        return sorted((r.frame.index, r.track_key, r.class_name, round(r.score, 9),
                       tuple(round(float(v), 9) for v in r.as_array()))
                      for r in Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK)
                      .select_related("frame"))

    before = facts()
    keys = {k for _, k, *_ in before}
    assert len(keys) >= 3 and all(0.0 <= r[3] <= 1.0 for r in before)
    for key in keys:  # a track's boxes: one per frame, one class, one confidence, one size
        mine = [r for r in before if r[1] == key]
        assert len({r[0] for r in mine}) == len(mine) and len({r[2] for r in mine}) == 1
        assert len({r[3] for r in mine}) == 1 and len({r[4][3:6] for r in mine}) == 1
    assert precompute.precompute_tracks(scene.pk, version)["skipped"]
    assert facts() == before
    PrecomputeRun.objects.filter(scene=scene, frame=None, step=precompute.TRACKS_STEP).delete()
    precompute.precompute_tracks(scene.pk, version)
    assert facts() == before
    info = PrecomputeRun.objects.get(scene=scene, frame=None, step=precompute.TRACKS_STEP).info
    assert info["track_proposals"] == len(keys)
    from tasks.actions.annotation.engine import frame_proposals
    from tests.platform.test_api import make_assignment

    answer = frame_proposals(make_assignment(scene, end=3), 0)
    assert answer and all(p["kind"] != Proposal.Kind.TRACK for p in answer)


@pytest.mark.django_db
def test_frame_job_twice_is_a_no_op(media_dir):
    scene = _import_synthetic(1)
    frame = scene.frames.get()
    version = precompute.model_version()
    first = precompute.precompute_frame(frame.pk, version)
    n = Proposal.objects.count()
    second = precompute.precompute_frame(frame.pk, version)
    assert second["skipped"] and not first.get("skipped")
    assert Proposal.objects.count() == n


@pytest.mark.django_db
def test_the_scorer_is_part_of_the_version_and_can_be_switched_off(media_dir, settings):
    from django.core.exceptions import ImproperlyConfigured

    from sane import proposals

    scored = precompute.model_version()
    assert precompute.scorer_name() == proposals.DEFAULT_SCORER and f"+{proposals.DEFAULT_SCORER}-" in scored
    assert precompute.min_shown_score() == proposals.MIN_SHOWN_SCORE
    settings.SANE_PROPOSAL_MIN_SCORE = "0.55"
    assert precompute.min_shown_score() == 0.55
    settings.SANE_PROPOSAL_MIN_SCORE = "high"
    with pytest.raises(ImproperlyConfigured, match="SANE_PROPOSAL_MIN_SCORE"):
        precompute.min_shown_score()
    settings.SANE_PROPOSAL_SCORER = "none"  # geometric confidence: nothing is hidden
    assert precompute.min_shown_score() == 0.0
    plain = precompute.model_version()
    assert plain != scored and "+" + proposals.DEFAULT_SCORER not in plain
    scene = _import_synthetic(1)
    precompute.precompute_frame(scene.frames.get().pk, plain)
    row = Proposal.objects.filter(frame__scene=scene).first()
    assert row.model_version == plain and "scored by" not in row.model_name


def test_default_settings_redeliver_a_lost_workers_job_within_five_minutes(monkeypatch):
    """The Redis transport hands an unacknowledged job to another worker after the visibility timeout,
    looking every restore interval: under the defaults both together stay under 5 minutes (the SIGKILL
    test below shows the mechanism with a shorter timeout)."""
    from sane_platform import celery

    monkeypatch.delenv("CELERY_VISIBILITY_TIMEOUT", raising=False)
    options = celery.broker_transport_options()
    assert options["unacked_restore_throttle"] == 1  # every look scans (kombu's default: every 10th)
    assert options["visibility_timeout"] + options["unacked_restore_interval"] <= 300
    assert options["unacked_mutex_expire"] <= 300 - options["visibility_timeout"]
    # no job waits longer than the timeout before it runs: retries back off for at most a minute
    assert celery.SaneTask.retry_backoff_max + 60 <= options["visibility_timeout"]
    monkeypatch.setenv("CELERY_VISIBILITY_TIMEOUT", "8")
    assert celery.broker_transport_options()["visibility_timeout"] == 8
    monkeypatch.setenv("CELERY_VISIBILITY_TIMEOUT", "soon")
    with pytest.raises(ValueError, match="CELERY_VISIBILITY_TIMEOUT"):
        celery.visibility_timeout()
    assert celery.app.conf.broker_transport_options["unacked_restore_throttle"] == 1  # what the app uses


def _worker_env(media_dir):
    return {"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir), "CELERY_VISIBILITY_TIMEOUT": "8"}


def _wait_ready(scene_id, timeout=300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        scene = Scene.objects.get(pk=scene_id)
        if scene.status in (Scene.Status.READY, Scene.Status.FAILED):
            return scene
        time.sleep(0.5)
    raise AssertionError(f"scene {scene_id} not ready after {timeout} s: {Scene.objects.get(pk=scene_id).status}")


def _send(client_app, scene):
    """Queue the same chord the platform queues, through the real broker."""
    from celery import chord

    version = precompute.model_version()
    header = [client_app.signature("tasks.precompute_frame", args=(fid, version)).set(immutable=True)
              for fid in scene.frames.order_by("index").values_list("pk", flat=True)]
    return chord(header, app=client_app)(client_app.signature("tasks.precompute_tracks", args=(scene.pk, version)))


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)
def test_real_worker_precomputes_a_scene(scene_source, media_dir, celery_worker_factory, client_app):
    import_test_scenes(scene_source, "p", frames=5)
    scene = Scene.objects.order_by("frame_count").first()  # KITTI's 5-frame sequence, or the synthetic one
    assert scene.frame_count == 5
    celery_worker_factory(env=_worker_env(media_dir))
    _send(client_app, scene).get(timeout=300)
    scene = _wait_ready(scene.pk)
    assert scene.status == Scene.Status.READY
    assert Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.AUTO).count() >= scene.frame_count
    before = (Proposal.objects.count(), PrecomputeRun.objects.count())
    _send(client_app, scene).get(timeout=300)
    assert (Proposal.objects.count(), PrecomputeRun.objects.count()) == before


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)
def test_killed_worker_is_redelivered_and_completes(scene_source, media_dir, celery_worker_factory, client_app):
    import_test_scenes(scene_source, "p", frames=12)
    scene = Scene.objects.order_by("-frame_count").first()  # KITTI's 12-frame sequence, or the synthetic one
    assert scene.frame_count == 12
    worker = celery_worker_factory(env=_worker_env(media_dir))
    _send(client_app, scene)
    deadline = time.monotonic() + 240
    while PrecomputeRun.objects.filter(scene=scene).count() < 1 and time.monotonic() < deadline:
        time.sleep(0.2)
    done_before_kill = PrecomputeRun.objects.filter(scene=scene).count()
    worker.kill(9)  # SIGKILL mid-scene: its current job is unacknowledged
    assert done_before_kill < scene.frame_count
    celery_worker_factory(env=_worker_env(media_dir))
    scene = _wait_ready(scene.pk, timeout=400)
    assert scene.status == Scene.Status.READY
    assert PrecomputeRun.objects.filter(scene=scene, step="frame").count() == Frame.objects.filter(scene=scene).count()
    # no duplicates from the redelivery
    for frame in scene.frames.all():
        ordinals = list(frame.proposals.filter(kind="auto").values_list("ordinal", flat=True))
        assert len(ordinals) == len(set(ordinals))
