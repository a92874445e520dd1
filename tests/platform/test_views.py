"""The web process answers: home, health check, admin login, API schema, three.js from npm."""

from __future__ import annotations

import io
import tomllib
from pathlib import Path

import pytest
from django.contrib.staticfiles import finders
from django.core.management import call_command

from tasks.models import Assignment
from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db


def test_home_page_links_admin_and_imports_three(client):
    page = client.get("/")
    assert page.status_code == 200
    html = page.content.decode()
    assert "/admin/" in html
    assert "vendor/three/build/three.module.js" in html


def test_healthz(client):
    res = client.get("/healthz")
    assert res.status_code == 200
    assert res.json()["database"] == "ok"


def test_admin_login_page(client):
    res = client.get("/admin/login/")
    assert res.status_code == 200
    assert b"Django administration" in res.content or b"Log in" in res.content


def test_openapi_schema(admin_client):
    res = admin_client.get("/api/schema/")
    assert res.status_code == 200
    assert b"openapi" in res.content


def test_three_served_by_staticfiles_from_node_modules():
    path = finders.find("vendor/three/build/three.module.js")
    assert path and "node_modules" in path
    assert finders.find("vendor/three/addons/controls/OrbitControls.js")


def test_bootstrap_admin_prints_password_and_can_log_in(client, capsys):
    call_command("bootstrap_admin", "--username", "boss")
    out = capsys.readouterr().out
    password = out.strip().split("password=")[1]
    assert client.login(username="boss", password=password)
    call_command("bootstrap_admin", "--username", "boss", "--password", "s3cret-pass-123")
    assert client.login(username="boss", password="s3cret-pass-123")


def test_home_links_review_and_the_demo_task(client, admin_user, media_dir):
    assert "/review/" in client.get("/").content.decode()
    assert "Demo task" not in client.get("/").content.decode()  # no demo loaded: no dead link
    call_command("demo_setup", frames=2, stdout=io.StringIO())
    assignment = Assignment.objects.get(user=admin_user)
    html = client.get("/").content.decode()
    assert f'href="/annotate/assignment/{assignment.pk}/"' in html


def test_favicon_answers_with_an_icon(client):
    res = client.get("/favicon.ico")
    assert res.status_code == 200 and res["Content-Type"] == "image/x-icon"
    body = b"".join(res) if res.streaming else res.content
    assert body[:4] == b"\x00\x00\x01\x00" and b"PNG" in body[:40]  # an ICO holding a PNG


def test_pyproject_license_is_an_spdx_string():
    data = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert data["project"]["license"] == "Apache-2.0"
