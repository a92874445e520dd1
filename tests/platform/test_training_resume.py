"""A training job killed with SIGKILL after its first checkpoint resumes from it, to the very weights an
uninterrupted run gives.

``manage.py train_segmenter --here`` runs in a subprocess on the test database and media folder; it
is killed (kill -9: no clean-up runs, the project's advisory lock dies with its connection) once the
run records a checkpoint. The next delivery of the job (``run_training`` here) takes the lock, counts
the resume, continues from the stored checkpoint and registers a model with the same version (the
sha256 of its file) as ``train_model`` gives in one go on the same frames."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sane.segmentation.train import train_model
from tasks.actions.training import runs
from tasks.actions.training.data import training_frames
from tasks.models import SegmenterModel, TrainingRun
from tests.conftest import ROOT
from tests.platform.fixtures import media_dir, worker_database_url  # noqa: F401
from tests.platform.test_training_data import TINY, make_reviewed_project

# 20 steps, a checkpoint every 2: the kill lands while most of the run is still ahead.
SETTINGS = {**TINY, "steps": 20, "checkpoint_every": 2}


def _wait_for_checkpoint(proc, run_filter, timeout=120.0) -> TrainingRun:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = TrainingRun.objects.filter(**run_filter).first()
        if run is not None and run.checkpoint_step > 0:
            return run
        if proc.poll() is not None:
            raise AssertionError(f"the training process ended before its first checkpoint: {proc.stderr.read()}")
        time.sleep(0.02)
    raise AssertionError("no checkpoint within the timeout")


@pytest.mark.django_db(transaction=True)  # the subprocess reads and writes the same database
def test_a_killed_training_job_resumes_from_its_checkpoint(media_dir, tmp_path, one_torch_thread):
    project = make_reviewed_project("resume")
    env = {**os.environ, "DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir),
           "CELERY_BROKER_URL": "", "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(  # noqa: S603 - our own interpreter and command
        [sys.executable, str(ROOT / "manage.py"), "train_segmenter", "--project", "resume", "--here",
         "--train-settings", json.dumps(SETTINGS)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        run = _wait_for_checkpoint(proc, {"project": project})
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    run.refresh_from_db()
    killed_at = run.checkpoint_step
    assert run.status == TrainingRun.Status.RUNNING and 0 < killed_at < 20  # killed mid-way
    assert not SegmenterModel.objects.filter(project=project).exists()
    assert run.checkpoint.startswith(f"training/run-{run.pk}/seed-0-")

    result = runs.run_training(run.pk)  # the job's next delivery
    run.refresh_from_db()
    assert result["status"] == run.status == TrainingRun.Status.DONE
    assert run.resumed == 1 and run.checkpoint_step == 20  # the resumed run went on checkpointing
    record = result["seeds"]["0"]["record"]
    assert record["resumed_from"] == killed_at and record["steps"] == 20
    [model] = SegmenterModel.objects.filter(project=project)
    # bit-identical to an uninterrupted run on the same frames with the same settings
    straight = train_model(training_frames(project).train, runs.spec_for(run.settings, 0))
    assert straight.version == model.version
