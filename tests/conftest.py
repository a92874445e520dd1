"""Shared fixtures: where the real data lives, and the CI rule that missing data fails the run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def shared_data_dir() -> Path:
    """``SANE_DATA_DIR`` if set, else ``../shared/data`` beside the checkout."""
    env = os.environ.get("SANE_DATA_DIR")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def has_real_data() -> bool:
    """Whether the real data folder is there (``data_dir`` skips, or under CI fails, without it)."""
    return (shared_data_dir() / "kitti").is_dir()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    path = shared_data_dir()
    if not has_real_data():
        msg = f"real data folder not found at {path} (set SANE_DATA_DIR)"
        if IN_CI:
            pytest.fail(msg + " -- required under CI=true")
        pytest.skip(msg)
    return path


@pytest.fixture(scope="session")
def kitti_object_dir(data_dir) -> Path:
    return data_dir / "kitti" / "object"


@pytest.fixture(scope="session")
def kitti_tracking_dir(data_dir) -> Path:
    return data_dir / "kitti" / "tracking"


@pytest.fixture(scope="session")
def nuscenes_dir(data_dir) -> Path:
    return data_dir / "nuscenes"


@pytest.fixture(autouse=True)
def eager_platform_jobs():
    """Jobs the code under test queues run in-process, as in the embedded default, even when CI
    configures a broker. Tests that need a real worker send through the ``client_app`` fixture."""
    from sane_platform.celery import app

    previous = app.conf.task_always_eager, app.conf.task_eager_propagates
    app.conf.task_always_eager, app.conf.task_eager_propagates = True, True
    yield
    app.conf.task_always_eager, app.conf.task_eager_propagates = previous


@pytest.fixture
def one_torch_thread():
    """Training is bit-reproducible (a resumed run equals an uninterrupted one) at one torch thread:
    with more, a resumed run agrees only to about 1e-6, as the threads' partial sums differ."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
