"""docker-compose.yml cannot run here (no Docker engine): check that it parses and is complete."""

from __future__ import annotations

import yaml

from tests.conftest import ROOT


def test_compose_names_services_with_healthchecks_and_volumes():
    doc = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = doc["services"]
    assert {"postgres", "redis", "web", "worker"} <= set(services)
    for name in ("postgres", "redis", "web", "worker"):
        assert "healthcheck" in services[name], name
    assert "gunicorn" in services["web"]["command"]
    assert "celery -A sane_platform worker" in services["worker"]["command"]
    assert {"pgdata", "redisdata", "media"} <= set(doc["volumes"])
    for name in ("web", "worker"):
        env = services[name]["environment"]
        assert env["DATABASE_URL"].startswith("postgres://")
        assert env["CELERY_BROKER_URL"].startswith("redis://")
        assert services[name]["depends_on"]["postgres"]["condition"] == "service_healthy"
