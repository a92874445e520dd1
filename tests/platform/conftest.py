"""What platform tests run on: their scenes (real KITTI or synthetic), Redis and a real Celery worker process.

Outside CI a missing service skips its tests; under CI=true it fails them. Missing real data skips
nothing here: the scenes are then synthetic (see ``scene_source``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

from tests.conftest import IN_CI, ROOT, has_real_data
from tests.platform.fixtures import SYNTHETIC

LOCAL_TEST_BROKER = "redis://127.0.0.1:6379/15"


def _missing(msg: str):
    if IN_CI:
        pytest.fail(msg + " -- required under CI=true")
    pytest.skip(msg)


SCENE_CHOICES = ("kitti", SYNTHETIC)


@pytest.fixture(scope="session")
def scene_source(request):
    """What the platform tests' scenes come from: the real KITTI tracking folder (``kitti_tracking_dir``) when
    the shared data is there, else ``SYNTHETIC`` (import them with ``fixtures.import_test_scenes``).

    API, review, QA, export and crowd tests need no real data: seeded synthetic scenes, with exact reference
    boxes, poses and a KITTI-like calibration, serve them as well. ``SANE_TEST_SCENES=synthetic`` takes the
    synthetic scenes even where the data is; ``SANE_TEST_SCENES=kitti`` takes the real data or nothing (the
    tests skip without it, and fail under CI=true, as ``data_dir`` does).
    """
    choice = os.environ.get("SANE_TEST_SCENES", "").strip().lower()
    if choice and choice not in SCENE_CHOICES:
        pytest.fail(f"SANE_TEST_SCENES must be one of {SCENE_CHOICES} or unset, not {choice!r}")
    if choice == SYNTHETIC or (not choice and not has_real_data()):
        return SYNTHETIC
    return request.getfixturevalue("kitti_tracking_dir")


@pytest.fixture(scope="session")
def broker_url() -> str:
    """The configured Redis broker, or a local test database on Redis when none is configured."""
    url = os.environ.get("CELERY_BROKER_URL") or LOCAL_TEST_BROKER
    import redis

    try:
        redis.Redis.from_url(url, socket_connect_timeout=2).ping()
    except (redis.RedisError, OSError, ValueError) as exc:  # any connection failure means the service is absent
        _missing(f"Redis broker {url} not reachable ({exc.__class__.__name__})")
    return url


class WorkerProcess:
    """A `celery -A sane_platform worker` subprocess with its own name and log file."""

    def __init__(self, broker: str, env: dict | None = None, concurrency: int = 1, log_dir=None):
        self.name = f"test-{uuid.uuid4().hex[:8]}"
        self.broker = broker
        self.env = {**os.environ, "CELERY_BROKER_URL": broker, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.env.setdefault("REDIS_URL", broker)
        self.concurrency = concurrency
        self.log_path = Path(log_dir or os.environ.get("SANE_VAR_DIR") or tempfile.gettempdir()) / f"{self.name}.log"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 60.0) -> WorkerProcess:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "w")
        pool = ["--pool=solo"] if self.concurrency == 1 else ["--pool=prefork", f"--concurrency={self.concurrency}"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "celery", "-A", "sane_platform", "worker", "-n", f"{self.name}@%h",
             "--without-gossip", "--without-mingle", "--loglevel=INFO", *pool],
            cwd=ROOT, env=self.env, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"worker exited early:\n{self.log_path.read_text()}")
            if "ready." in self.log_path.read_text():
                return self
            time.sleep(0.3)
        raise RuntimeError(f"worker did not become ready:\n{self.log_path.read_text()}")

    def kill(self, sig=9) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            self.proc.wait(timeout=30)

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, 15)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.kill()
        if getattr(self, "_log", None):
            self._log.close()


@pytest.fixture
def celery_worker_factory(broker_url):
    """Start real worker processes; all are stopped at the end of the test."""
    started: list[WorkerProcess] = []

    def start(**kwargs) -> WorkerProcess:
        worker = WorkerProcess(broker_url, **kwargs).start()
        started.append(worker)
        return worker

    yield start
    for worker in started:
        worker.stop()


@pytest.fixture
def client_app(broker_url):
    """A Celery client bound to the real broker and result backend (the test process may be eager)."""
    from celery import Celery

    app = Celery("sane-test-client", broker=broker_url, backend=os.environ.get("REDIS_URL") or broker_url,
                 set_as_current=False)
    app.conf.update(task_serializer="json", result_serializer="json", accept_content=["json"])
    yield app
    app.close()
