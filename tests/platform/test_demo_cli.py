"""`make demo` for a project manager (issue 17): progress lines, the admin account kept unless asked,
SANE_SITE_URL reaching every step and the server, and a closing block with the account and the links
(issue 26: which need the admin's sign-in, and a crowd worker's start link that opens without one)."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from django.contrib.auth import get_user_model
from django.core.management import call_command

from tasks.models import Assignment
from tests.platform.fixtures import media_dir  # noqa: F401
from workers.models import Publication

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
    # nothing published yet: the block says how, instead of a link
    assert "no task published yet: manage.py publish_tasks --project Demo --backend builtin" in block


def _sections(block: str) -> tuple[str, str]:
    """(the links that need the admin's sign-in, the links that do not), as the block groups them."""
    assert "sign in with it first" in block and "no sign-in needed:" in block
    signed, public = block.split("sign in with it first", 1)[1].split("no sign-in needed:", 1)
    return signed, public


def test_the_closing_block_says_which_links_need_the_sign_in_and_its_crowd_link_opens_anonymously(
        media_dir, settings, tmp_path, client):
    settings.SITE_URL = "http://127.0.0.1:8301"
    run("bootstrap_admin", "--remember", str(tmp_path / "demo-admin.txt"))
    staff = run("demo_setup", "--frames", "2").split("annotate as admin: ")[1].split()[0]
    published = run("publish_tasks", "--project", "Demo", "--backend", "builtin")
    assert "published " in published and "/crowd/start/" in published
    signed, public = _sections(run("demo_summary", "--remember", str(tmp_path / "demo-admin.txt")))
    site = "http://127.0.0.1:8301"
    assert f"{site}/admin/" in signed and staff in signed and f"{site}/review/" in signed
    assert "/crowd/" not in signed and staff not in public and f"{site}/api/docs/" in public
    crowd = public.split("crowd worker start link:")[1].split()[0]
    assert crowd.startswith(f"{site}/crowd/start/")

    # the links of the first group really send a visitor who has not signed in to the sign-in page ...
    for url in (f"{site}/admin/", staff, f"{site}/review/"):
        res = client.get(url.removeprefix(site))
        assert res.status_code == 302 and res["Location"].startswith("/admin/login/"), url
    # ... and the crowd link opens for one: the offer, Start, then the worker's own annotation page
    start = crowd.removeprefix(site)
    page = client.get(start)
    assert page.status_code == 200 and b"Start the task" in page.content
    res = client.post(start)
    assert res.status_code == 302 and res["Location"].startswith("/annotate/")
    tool = client.get(res["Location"])
    assert tool.status_code == 200 and "annotate/tool.html" in [t.name for t in tool.templates]
    assert Assignment.objects.filter(annotator__isnull=False, user__isnull=True).count() == 1  # the worker's own

    # a second `make demo` on another port: the task stays published once, the link follows the port
    settings.SITE_URL = "http://127.0.0.1:8302"
    again = run("publish_tasks", "--project", "Demo", "--backend", "builtin")
    assert "0 of 1 task(s)" in again and Publication.objects.count() == 1
    _, public = _sections(run("demo_summary"))
    moved = public.split("crowd worker start link:")[1].split()[0]
    assert moved == crowd.replace("8301", "8302")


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
        ["migrate", "bootstrap_admin", "demo_setup", "publish_tasks", "demo_summary", "runserver"]
    assert all(c.startswith("SITE=http://127.0.0.1:8301 ") for c in calls)
    assert calls[-1].endswith("runserver 127.0.0.1:8301")
    assert calls[3].endswith("publish_tasks --project Demo --backend builtin")  # the crowd link's task
    assert sum(line.startswith("==> ") for line in lines) == 5  # a progress line before each step
    assert "--reset-password" not in calls[1]
    assert "--reset-password" in [c for c in make("RESET_ADMIN=1") if "bootstrap_admin" in c][0]
