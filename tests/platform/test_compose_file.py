"""docker-compose.yml as written: complete, healthy with its defaults, and in step with README's table.

No Docker engine runs here or in CI, so nothing is started: the file is parsed and checked, web's
healthcheck probe is run against the Django app, and a Compose client validates the file where one is
installed (``docker compose config``; PyPI's compose-go wheel ships the real Compose v2 binary).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import urllib.request
from pathlib import Path

import pytest
import yaml
from django.http.request import validate_host
from django.test import override_settings

from sane_platform.settings import env_list
from tests.conftest import IN_CI, ROOT

COMPOSE = ROOT / "docker-compose.yml"
APP_SERVICES = ("web", "worker", "beat")  # the platform's own processes: one image, one environment
ONE_SHOT = {"createbuckets": "creates the bucket and exits: a healthcheck has nothing to watch"}
# variables of the other services' own images, not of the platform (README does not list them)
WELL_KNOWN_PREFIXES = ("POSTGRES_", "MINIO_")
# README variables that the shared environment leaves out on purpose
NOT_DEPLOYED = {
    "SANE_DATA_DIR": "the sample data of the tests and benchmarks, not of a deployment",
    "SANE_TEST_SCENES": "chooses the test suite's scenes",
    "SANE_TEST_ORDER": "the test suite's order (CI's newcomer run reverses it)",
    "SANE_VAR_DIR": "the embedded default's SQLite database and media; compose has PostgreSQL and MEDIA_ROOT",
    "STATIC_ROOT": "fixed when the image is built (collectstatic); changed at run time, whitenoise would "
                   "serve an empty folder",
    "SANE_ADMIN_USER": "read by the one-off `docker compose run --rm -e SANE_ADMIN_PASSWORD=... web "
                       "python manage.py bootstrap_admin`, never by a running service",
    "SANE_ADMIN_PASSWORD": "as SANE_ADMIN_USER (and a password does not belong in a shared environment)",
    "SANE_ADMIN_EMAIL": "as SANE_ADMIN_USER",
}
# compose defaults that differ from README's on purpose: what a deployment on these services needs
DIFFERENT_DEFAULTS = {
    "SANE_PROFILE": "production",
    "ALLOWED_HOSTS": "localhost,127.0.0.1",  # a browser on this machine; no test client's testserver
    "DATABASE_URL": "postgres://sane:sane@postgres:5432/sane",
    "CELERY_BROKER_URL": "redis://redis:6379/0",
    "REDIS_URL": "redis://redis:6379/1",
    "MEDIA_ROOT": "/data/media",  # the media volume
    "SANE_S3_BUCKET": "sane",  # the minio service's bucket, made by createbuckets
    "SANE_S3_ENDPOINT_URL": "http://minio:9000",
    "SANE_S3_REGION": "us-east-1",  # MinIO's default region
}
# the URLs and paths of this file's own services and volumes: fixed, not ${NAME:-...}
WIRED = {"DATABASE_URL", "CELERY_BROKER_URL", "REDIS_URL", "CELERY_RESULT_BACKEND", "MEDIA_ROOT"}
_INTERPOLATION = re.compile(r"^\$\{(?P<name>[A-Z0-9_]+)(?P<op>:-|:\?)(?P<rest>.*)\}$", re.S)


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def _env() -> dict:
    return _compose()["x-environment"]


def _compose_default(name: str, value: str) -> str | None:
    """The value ``${NAME:-default}`` gives when NAME is unset; None for a required ``${NAME:?...}``."""
    if name in WIRED:
        assert "$" not in str(value), f"{name} is wired to this file's services: fixed"
        return str(value)
    match = _INTERPOLATION.match(str(value))
    assert match, f"{name}: {value!r} is not ${{{name}:-default}}: the environment could not override it"
    assert match["name"] == name, f"{name} is read from ${match['name']}, not ${name}"
    return None if match["op"] == ":?" else match["rest"]


def _readme_table() -> dict[str, str]:
    """README's configuration table: variable name -> its default cell (a row may name several)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Configuration", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].startswith("`"):
            continue
        names = re.findall(r"`([A-Z][A-Z0-9_]*)`", cells[0])
        for i, name in enumerate(names):
            rows[name] = (cells[1], i, len(names))
    assert len(rows) > 20, "README's configuration table was not found"
    return rows


def _readme_default(cell: str, index: int, count: int) -> str | None:
    """The literal default of a README cell: "empty..." is "", "`60`" is 60, "`3`, `1.0`" is one per
    variable of the row; None where the cell describes it in words ("`true` in production", ...)."""
    if cell.startswith("empty"):
        return ""
    parts = [p.strip() for p in re.sub(r"\([^)]*\)", "", cell).split(",")]
    if parts and all(re.fullmatch(r"`[^`]*`", p) for p in parts) and len(parts) == count:
        return parts[index].strip("`")
    return None


def test_every_service_has_a_healthcheck_and_the_one_shot_does_not_restart():
    services = _compose()["services"]
    assert {"postgres", "redis", "minio", "createbuckets", *APP_SERVICES} <= set(services)
    for name, service in services.items():
        if name in ONE_SHOT:
            assert service.get("restart") == "no", f"{name} must run once: restart: \"no\""
            continue
        test = service.get("healthcheck", {}).get("test")
        assert test and test[0] in ("CMD", "CMD-SHELL"), f"{name} has no healthcheck"
    assert "pg_isready" in " ".join(services["postgres"]["healthcheck"]["test"])
    assert services["redis"]["healthcheck"]["test"][1:] == ["redis-cli", "ping"]


def test_images_are_pinned():
    for name, service in _compose()["services"].items():
        if "build" in service:
            continue
        image = service["image"]
        repo, _, tag = image.rpartition(":") if ":" in image.split("/")[-1] else (image, "", "")
        assert tag and tag != "latest", f"{name}: {image} is not pinned to a tag"


def test_app_services_share_one_environment_and_wait_for_their_services():
    doc = _compose()
    services = doc["services"]
    for name in APP_SERVICES:
        # the YAML alias *env: the very same mapping, not a copy that could drift
        assert services[name]["environment"] is doc["x-environment"], name
        depends = services[name]["depends_on"]
        assert depends["postgres"]["condition"] == "service_healthy", name
        assert depends["redis"]["condition"] == "service_healthy", name
        assert depends["createbuckets"]["condition"] == "service_completed_successfully", name
    assert services["createbuckets"]["depends_on"]["minio"]["condition"] == "service_healthy"
    assert {"pgdata", "redisdata", "miniodata", "media"} <= set(doc["volumes"])
    assert "pgdata:/var/lib/postgresql/data" in services["postgres"]["volumes"]
    assert "miniodata:/data" in services["minio"]["volumes"]


def test_the_environment_is_readmes_configuration_table():
    env, table = _env(), _readme_table()
    unknown = [n for n in env if n not in table and not n.startswith(WELL_KNOWN_PREFIXES)]
    assert not unknown, f"in the compose environment but not in README's configuration table: {unknown}"
    missing = [n for n in table if n not in env and n not in NOT_DEPLOYED]
    assert not missing, f"in README's table but not in the compose environment: {missing}"
    assert not set(NOT_DEPLOYED) & set(env), "a variable is both left out on purpose and there"
    assert {"SANE_S3_REGION", "SANE_S3_PREFIX", "SANE_S3_BUCKET", "SANE_S3_ENDPOINT_URL"} <= set(env)


def test_the_environments_defaults_are_readmes_unless_a_deployment_needs_another():
    env, table = _env(), _readme_table()
    assert _compose_default("SECRET_KEY", env["SECRET_KEY"]) is None, "no default secret key: it must be set"
    for name, value in env.items():
        default = _compose_default(name, value)
        if name in DIFFERENT_DEFAULTS:
            assert default == DIFFERENT_DEFAULTS[name], name
            continue
        readme = _readme_default(*table[name]) if name in table else None
        if readme is not None:
            assert default == readme, f"{name}: compose's default {default!r}, README's {readme!r}"
    # production settings whose README default is said in words
    assert _compose_default("DEBUG", env["DEBUG"]) == "false"
    assert _compose_default("SECURE_SSL_REDIRECT", env["SECURE_SSL_REDIRECT"]) == "false"  # plain HTTP :8000


def test_the_store_is_the_minio_service_with_the_apps_credentials():
    doc = _compose()
    env, minio, buckets = doc["x-environment"], doc["services"]["minio"], doc["services"]["createbuckets"]
    assert _compose_default("SANE_S3_ENDPOINT_URL", env["SANE_S3_ENDPOINT_URL"]) == "http://minio:9000"
    assert minio["command"][:2] == ["server", "/data"]  # the S3 API on its default port, 9000
    # curl is not in recent MinIO images: the probe is their own mc
    assert minio["healthcheck"]["test"] == ["CMD", "mc", "ready", "local"]
    for service in (minio, buckets):
        assert service["environment"]["MINIO_ROOT_USER"] == env["AWS_ACCESS_KEY_ID"]
        assert service["environment"]["MINIO_ROOT_PASSWORD"] == env["AWS_SECRET_ACCESS_KEY"]
    assert buckets["environment"]["SANE_S3_BUCKET"] == env["SANE_S3_BUCKET"]
    script = buckets["entrypoint"][-1]
    assert "http://minio:9000" in script and 'mc mb --ignore-existing "sane/$$SANE_S3_BUCKET"' in script
    assert 'mc anonymous set none "sane/$$SANE_S3_BUCKET"' in script  # private: media go out signed


def test_worker_and_beat_healthchecks_ping_their_own_node():
    services = _compose()["services"]
    worker = services["worker"]["healthcheck"]["test"]
    assert worker[0] == "CMD-SHELL" and "inspect ping -d celery@$$HOSTNAME" in worker[1]
    beat = services["beat"]
    assert "--enable-remote-control" in beat["command"]  # beat answers ping only with it
    assert "inspect ping -d celerybeat@$$HOSTNAME" in beat["healthcheck"]["test"][1]
    # the Celery this project installs has the option (celery beat would refuse to start without it)
    from celery.bin.beat import beat as beat_command

    assert "--enable-remote-control" in {opt for p in beat_command.params for opt in p.opts}


def _web_probe() -> str:
    web = _compose()["services"]["web"]
    assert "--bind 0.0.0.0:8000" in web["command"]
    test = web["healthcheck"]["test"]
    assert test[:3] == ["CMD", "python", "-c"], "web's probe: python (the image has no curl)"
    return test[3]


def _probe_request(monkeypatch, allowed_hosts: str) -> urllib.request.Request:
    """Run web's healthcheck code as the container would, ALLOWED_HOSTS set, catching its request."""
    sent = []
    monkeypatch.setenv("ALLOWED_HOSTS", allowed_hosts)
    monkeypatch.setattr(urllib.request, "urlopen", lambda req, timeout: sent.append(req))
    exec(_web_probe(), {})  # noqa: S102 -- the file's own healthcheck, nothing from outside
    assert len(sent) == 1
    assert sent[0].full_url == "http://127.0.0.1:8000/healthz"
    return sent[0]


@pytest.mark.parametrize("allowed_hosts", [
    None,  # compose's default
    "sane.example.org",
    "sane.example.org,localhost",
    ".example.org",
    "*",
    " sane.example.org , 127.0.0.1",
])
def test_webs_healthcheck_is_accepted_whatever_allowed_hosts_is(monkeypatch, allowed_hosts):
    if allowed_hosts is None:
        allowed_hosts = _compose_default("ALLOWED_HOSTS", _env()["ALLOWED_HOSTS"])
    request = _probe_request(monkeypatch, allowed_hosts)
    parsed = env_list("ALLOWED_HOSTS", [])  # as settings.py reads it (monkeypatched above)
    assert validate_host(request.get_header("Host"), parsed), (request.get_header("Host"), parsed)


@pytest.mark.django_db
def test_webs_healthcheck_gets_200_from_the_app_in_production_settings(client, monkeypatch):
    """The probe against the real view, with compose's ALLOWED_HOSTS and SSL redirect on: no 400, no 301."""
    allowed_hosts = _compose_default("ALLOWED_HOSTS", _env()["ALLOWED_HOSTS"])
    request = _probe_request(monkeypatch, allowed_hosts)
    headers = {k.lower(): v for k, v in request.header_items()}
    with override_settings(ALLOWED_HOSTS=env_list("ALLOWED_HOSTS", []), SECURE_SSL_REDIRECT=True,
                           SECURE_PROXY_SSL_HEADER=("HTTP_X_FORWARDED_PROTO", "https")):
        res = client.get("/healthz", headers=headers)
        assert res.status_code == 200, res.content
        assert res.json()["database"] == "ok"
        # without the probe's headers the same request fails: the old healthcheck's 400
        assert client.get("/healthz", headers={"host": "sane-web-1"}).status_code == 400


def _compose_clients() -> list[list[str]]:
    """Compose clients installed here: the compose-go wheel's binary (called directly: its console
    script drops the exit status), docker-compose on PATH, the docker CLI's compose plugin."""
    clients = []
    spec = importlib.util.find_spec("compose")
    if spec and spec.origin:
        binary = Path(spec.origin).parent / "docker-compose"
        if binary.is_file() and os.access(binary, os.X_OK):
            clients.append([str(binary)])
    for found in (shutil.which("docker-compose"),):
        if found and not clients:
            clients.append([found])
    docker = shutil.which("docker")
    if docker and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0:
        clients.append([docker, "compose"])
    return clients


def test_a_compose_client_accepts_the_file(tmp_path):
    clients = _compose_clients()
    declared = "compose-go" in (ROOT / "pyproject.toml").read_text()
    if not clients:
        # No Compose client is installed (none comes with the image's Python packages unless pyproject
        # names compose-go): the checks above are then all there is. Where pyproject names it, CI must
        # have it.
        assert not (IN_CI and declared), "compose-go is a dev dependency but its docker-compose is missing"
        return
    env_file = tmp_path / "empty.env"  # no .env of the checkout, no variables of this shell
    env_file.write_text("")
    base = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(tmp_path)}
    for client in clients:
        cmd = [*client, "-f", str(COMPOSE), "--env-file", str(env_file), "config"]
        done = subprocess.run([*cmd, "-q"], env={**base, "SECRET_KEY": "k" * 50},
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, (client, done.stdout, done.stderr)
        refused = subprocess.run([*cmd, "-q"], env=base, capture_output=True, text=True, timeout=60)
        assert refused.returncode != 0 and "SECRET_KEY" in refused.stderr, (client, refused.stderr)
