"""Headless Chromium for the browser tests: Debian's /usr/bin/chromium driven by Playwright.

Without Chromium the tests skip (outside CI) or fail (CI=true). WebGL runs on SwiftShader, so
three.js renders headless on any machine.

The scene the tools are driven on: sequence 0006 of the real KITTI tracking sample when the shared
data is there (required under CI=true, as everywhere), else a synthetic KITTI-like street, so the
tests run on a bare checkout too.

Screenshots go to the test's temporary folder; ``SANE_SCREENSHOT_DIR`` points them elsewhere
(``make screenshots`` sets it to docs/screenshots, for the README, and then needs the real data).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from django.core.management import call_command

from tests.conftest import IN_CI, shared_data_dir
from tests.platform.fixtures import media_dir  # noqa: F401

CHROMIUM = os.environ.get("SANE_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
SCREENSHOT_ENV = "SANE_SCREENSHOT_DIR"
SEQUENCE = "0006"
SYNTHETIC_FRAMES = 5  # the track tools (backward carry, carry to the end, interpolation) need 5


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


def screenshots_requested() -> Path | None:
    """The folder ``SANE_SCREENSHOT_DIR`` names, if set (``make screenshots``)."""
    value = os.environ.get(SCREENSHOT_ENV, "").strip()
    return Path(value).resolve() if value else None


@pytest.fixture
def screenshot_dir(tmp_path) -> Path:
    """Where the tests put their screenshots: the test's temporary folder, never the repository,
    unless ``SANE_SCREENSHOT_DIR`` asks for a folder."""
    folder = screenshots_requested() or tmp_path / "screenshots"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@dataclass
class ToolScene:
    """The imported scene the tests annotate, and the reference car they one-click, draw and track."""

    scene: object  # tasks.models.Scene
    real: bool  # KITTI sequence 0006 (True) or a synthetic street (False)

    def car(self, index: int = 0):
        """The reference Car the tests work on, on frame ``index``.

        KITTI: the first Car of frame 0 (as the figures were always measured). Synthetic: the Car
        with the most points of those in the bird's-eye view the tool opens on (x 0-40 m ahead,
        within 15 m to the side) and on the next frame too, so a one-click and the tracker have
        an object worth the name.
        """
        from tasks.models import ReferenceBox

        refs = ReferenceBox.objects.filter(frame__scene=self.scene, class_name="Car").order_by("id")
        if self.real:
            first = refs.filter(frame__index=0).first()
        else:
            first = self._best_synthetic_car(refs)
        return first if index == 0 else refs.get(frame__index=index, track_id=first.track_id)

    def _best_synthetic_car(self, refs):
        from sane.boxes import points_in_box
        from tasks.actions.frames import load_frame_points

        frame0 = self.scene.frames.get(index=0)
        points = load_frame_points(frame0)[:, :3].astype(np.float64)
        on_next = set(refs.filter(frame__index=1).values_list("track_id", flat=True))
        candidates = [r for r in refs.filter(frame=frame0) if r.track_id in on_next and 0 < r.x < 40 and abs(r.y) < 15]
        assert candidates, "the synthetic scene has no car in view on frames 0 and 1"
        return max(candidates, key=lambda r: (int(points_in_box(points, r.as_array()).sum()), -r.pk))


@pytest.fixture
def tool_scene(request, tmp_path, media_dir) -> ToolScene:  # noqa: F811
    """The real KITTI sequence 0006 (linked from the shared data, no copy) when the data is there,
    else one synthetic scene of two frames. Under CI=true the real data is required."""
    from tasks.actions import annotation as act
    from tasks.models import Scene

    act.clear_context_cache()
    data = shared_data_dir()
    if (data / "kitti").is_dir() or IN_CI:
        tracking = request.getfixturevalue("kitti_tracking_dir")  # fails under CI when the data is missing
        root = tmp_path / "kitti" / "training"
        for sub, name in (("velodyne", SEQUENCE), ("label_02", f"{SEQUENCE}.txt"), ("calib", f"{SEQUENCE}.txt"),
                          ("oxts", f"{SEQUENCE}.txt")):
            (root / sub).mkdir(parents=True)
            (root / sub / name).symlink_to(tracking / "training" / sub / name)
        call_command("import_scenes", "--project", "kitti", str(root), verbosity=0)
        return ToolScene(Scene.objects.get(), real=True)
    if screenshots_requested():
        pytest.fail(f"{SCREENSHOT_ENV} is set but the real data is not at {data}: the README's screenshots "
                    "show a real KITTI frame (set SANE_DATA_DIR)")
    call_command("import_scenes", "--project", "synthetic", "--synthetic", "1",
                 "--synthetic-frames", str(SYNTHETIC_FRAMES), verbosity=0)
    return ToolScene(Scene.objects.get(), real=False)
