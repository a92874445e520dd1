"""`make demo` for a project manager (issue 17): progress lines, the admin account kept unless asked,
SANE_SITE_URL reaching every step and the server, and a closing block with the account and the link."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from django.contrib.auth import get_user_model
from django.core.management import call_command

from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db
REPO = Path(__file__).resolve().parents[2]


def run(*args) -> str:
    out = io.StringIO()
    call_command(*args, stdout=out)
    return out.getvalue()


def test_an_existing_admin_keeps_its_password_unless_asked(client, tmp_path):
    remember = tmp_path / "demo-admin.txt"
    first = run("bootstrap_admin", "--username", "boss", "--remember", str(remember))
    password = first.split("password=")[1].split()[0]
    assert "created" in first and oct(remember.stat().st_mode & 0o777) == "0o600"
    again = run("bootstrap_admin", "--username", "boss", "--remember", str(remember))
    assert "kept" in again and f"password={password}" in again  # repeated, still valid
    assert client.login(username="boss", password=password)
    kept = run("bootstrap_admin", "--username", "boss")  # nothing remembered: not shown, still unchanged
    assert "password unchanged" in kept and "RESET_ADMIN=1" in kept
    assert client.login(username="boss", password=password)
    reset = run("bootstrap_admin", "--username", "boss", "--reset-password", "--remember", str(remember))
    new = reset.split("password=")[1].split()[0]
    assert "password reset" in reset and new != password
    assert not client.login(username="boss", password=password)
    assert client.login(username="boss", password=new)
    assert f"password={new}" in run("bootstrap_admin", "--username", "boss", "--remember", str(remember))
    user = get_user_model().objects.get(username="boss")
    user.set_password("changed-in-the-admin")
    user.save()
    later = run("bootstrap_admin", "--username", "boss", "--remember", str(remember))
    assert "password unchanged" in later and new not in later  # a stale remembered password is never shown


def test_the_closing_block_repeats_the_account_and_the_annotation_link(media_dir, settings, tmp_path):
    settings.SITE_URL = "http://127.0.0.1:8301"
    remember = tmp_path / "demo-admin.txt"
    password = run("bootstrap_admin", "--remember", str(remember)).split("password=")[1].split()[0]
    setup = run("demo_setup", "--frames", "2")
    link = setup.split("annotate as admin: ")[1].split()[0]
    assert link.startswith("http://127.0.0.1:8301/annotate/")
    block = run("demo_summary", "--remember", str(remember))
    assert "SAnE is starting on http://127.0.0.1:8301/" in block
    assert f"username=admin password={password}" in block
    assert link in block and "http://127.0.0.1:8301/review/" in block
    assert "8000" not in block


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_demo_passes_the_site_url_to_every_step_and_the_server(tmp_path):
    """The demo target run with a stand-in for Python that prints what it is given."""
    fake = tmp_path / "py"
    fake.write_text('#!/bin/sh\necho "SITE=$SANE_SITE_URL ARGS=$*"\n')
    fake.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("SANE_SITE_URL", "RESET_ADMIN", "MAKEFLAGS")}

    def make(*args) -> list[str]:
        out = subprocess.run(["make", "-s", "-o", "setup", "demo", f"PY={fake}", *args], cwd=REPO, env=env,
                             capture_output=True, text=True, timeout=60, check=True).stdout
        return out.splitlines()

    lines = make("PORT=8301")
    calls = [line for line in lines if line.startswith("SITE=")]
    assert [c.split("ARGS=manage.py ")[1].split()[0] for c in calls] == \
        ["migrate", "bootstrap_admin", "demo_setup", "demo_summary", "runserver"]
    assert all(c.startswith("SITE=http://127.0.0.1:8301 ") for c in calls)
    assert calls[-1].endswith("runserver 127.0.0.1:8301")
    assert sum(line.startswith("==> ") for line in lines) == 4  # a progress line before each step
    assert "--reset-password" not in calls[1]
    assert "--reset-password" in [c for c in make("RESET_ADMIN=1") if "bootstrap_admin" in c][0]
