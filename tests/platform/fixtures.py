"""Helpers shared by platform tests: an isolated media folder, a worker's view of the database, and the
scenes the tests work on (real KITTI or synthetic, see ``scene_source`` in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from django.conf import settings as django_settings

SYNTHETIC = "synthetic"  # what ``scene_source`` gives when the scenes are synthetic
# A few DontCare regions (image boxes: left, top, right, bottom) per synthetic frame, as KITTI's label
# files have them: the synthetic world labels no DontCare of its own.
SYNTHETIC_DONTCARE = ([1050.0, 160.0, 1130.0, 195.0], [80.0, 170.0, 150.0, 200.0])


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


_synthetic_scenes: dict = {}  # SyntheticConfig -> engine scene, made once per test session


def _import_synthetic(project: str, frames: int, seed: int = 0) -> None:
    """``import_scenes --synthetic 1``, the engine's scene made once per session (same seed, same arrays)."""
    from django.core.management import call_command

    import sane.synthetic

    make = sane.synthetic.make_scene

    def made_once(config=None, objects=None, **changes):
        if config is None or objects is not None or changes:
            return make(config, objects, **changes)
        if config not in _synthetic_scenes:
            _synthetic_scenes[config] = make(config)
        return _synthetic_scenes[config]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sane.synthetic, "make_scene", made_once)
        call_command("import_scenes", "--project", project, "--synthetic", "1", "--synthetic-frames", str(frames),
                     "--seed", str(seed), verbosity=0)


def import_test_scenes(source, project: str, frames: int) -> None:
    """Import the scenes of a test into ``project``: the KITTI folder ``source`` as it is, or, when ``source``
    is ``SYNTHETIC``, one synthetic scene of ``frames`` frames (seed 0) with DontCare regions added."""
    from django.core.management import call_command

    from tasks.models import DontCareRegion, Frame

    if source != SYNTHETIC:
        call_command("import_scenes", "--project", project, str(Path(source)), verbosity=0)
        return
    _import_synthetic(project, frames)
    DontCareRegion.objects.bulk_create([
        DontCareRegion(frame=frame, bbox2d=list(region))
        for frame in Frame.objects.filter(scene__project__name=project, scene__layout="synthetic")
        for region in SYNTHETIC_DONTCARE
    ])
