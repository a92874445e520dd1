"""Headless Chromium for the browser tests: Debian's /usr/bin/chromium driven by Playwright.

Without Chromium the tests skip (outside CI) or fail (CI=true). WebGL runs on SwiftShader, so
three.js renders headless on any machine.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.conftest import IN_CI, ROOT

CHROMIUM = os.environ.get("SANE_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
SCREENSHOTS = ROOT / "docs" / "screenshots"


def _missing(msg: str):
    if IN_CI:
        pytest.fail(msg + " -- required under CI=true")
    pytest.skip(msg)


@pytest.fixture
def chromium(monkeypatch):
    """A fresh headless Chromium per test (Playwright's sync API keeps an event loop running in this
    thread while it lives, so it must not outlive the test: Django refuses ORM calls next to one)."""
    if not os.access(CHROMIUM, os.X_OK):
        _missing(f"Chromium not found at {CHROMIUM} (apt-get install chromium, or set SANE_CHROMIUM)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("playwright is not installed (pip install playwright)")
    # the test itself checks the database between browser steps; the live server runs in its own thread
    monkeypatch.setenv("DJANGO_ALLOW_ASYNC_UNSAFE", "true")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()
            # the test's ORM calls ran next to Playwright's event loop, so Django kept them on a
            # connection of that context: close it here, or the test database cannot be dropped
            from django.db import connections

            connections.close_all()


@pytest.fixture
def screenshot_dir() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
