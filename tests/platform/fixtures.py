"""Helpers shared by platform tests: an isolated media folder and a worker's view of the database."""

from __future__ import annotations

import pytest
from django.conf import settings as django_settings


@pytest.fixture
def media_dir(tmp_path, settings):
    """Route default storage to a fresh folder for the test."""
    root = tmp_path / "media"
    root.mkdir()
    settings.MEDIA_ROOT = str(root)
    settings.STORAGES = {**django_settings.STORAGES, "default": {
        "BACKEND": "django.core.files.storage.FileSystemStorage",
        "OPTIONS": {"location": str(root), "base_url": "/media/"}}}
    return root


def stored_files(root) -> list:
    return [p for p in root.rglob("*") if p.is_file()]


def worker_database_url() -> str:
    """The URL of the database the test run uses right now (pytest-django's test database)."""
    from django.db import connection

    s = connection.settings_dict
    if s["ENGINE"].endswith("sqlite3"):
        return f"sqlite:///{s['NAME']}"
    auth = s["USER"] + (f":{s['PASSWORD']}" if s.get("PASSWORD") else "")
    return f"postgres://{auth}@{s['HOST'] or '127.0.0.1'}:{s['PORT'] or 5432}/{s['NAME']}"
