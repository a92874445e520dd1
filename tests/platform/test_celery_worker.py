"""A real Celery worker on the Redis broker executes a job and its result is stored."""

from __future__ import annotations

import uuid

import pytest

pytestmark = pytest.mark.celery_worker


def test_real_worker_runs_job_and_stores_result(celery_worker_factory, client_app):
    worker = celery_worker_factory()
    key = uuid.uuid4().hex
    async_result = client_app.send_task("tasks.health_check", args=[key])
    result = async_result.get(timeout=60)
    assert result["key"] == key
    assert "engine" in result
    # the result is stored in the backend: a fresh handle reads it back by id
    again = client_app.AsyncResult(async_result.id)
    assert again.state == "SUCCESS"
    assert again.result == result
    assert "tasks.health_check" in worker.log_path.read_text()


def test_worker_config_is_safe():
    import tasks.jobs  # noqa: F401  (registers the job)
    from sane_platform.celery import app

    conf = app.conf
    assert conf.task_acks_late is True
    assert conf.task_reject_on_worker_lost is True
    assert conf.task_serializer == "json"
    assert list(conf.accept_content) == ["json"]
    task = app.tasks["tasks.health_check"]
    assert 0 < task.max_retries <= 5


def test_eager_mode_without_broker(settings):
    """With no broker the same job runs in-process (the embedded default)."""
    from sane_platform.celery import app
    from tasks.jobs import health_check

    previous = app.conf.task_always_eager
    app.conf.task_always_eager = True
    try:
        assert health_check.delay("k").get(timeout=5)["key"] == "k"
    finally:
        app.conf.task_always_eager = previous
