"""Scenes without ego poses for the platform and browser tests: the synthetic 5-frame street with its
poses stripped, and the first frames of the real aiMotive sequence (which has none) when the shared
data is there. Both are imported through the platform's own import path into the test's media."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import IN_CI, shared_data_dir

SOURCES = ("synthetic", "aimotive")
FRAMES = 5
VEHICLES = ("Car", "Van", "Truck")


def aimotive_dir():
    """The shared aiMotive sequence folder; skips without it (fails under CI=true)."""
    path = shared_data_dir() / "aimotive" / "highway_night"
    if not (path / "scene.json").is_file():
        if IN_CI:
            pytest.fail(f"the aiMotive sample is missing at {path} -- required under CI=true")
        pytest.skip(f"the aiMotive sample is not at {path} (set SANE_DATA_DIR)")
    return path


def import_poseless(project: str, source: str, frames: int = FRAMES):
    """Import a scene of ``frames`` frames without poses into ``project``; returns the Scene row."""
    from sane.synthetic import SyntheticConfig, make_scene
    from tasks.actions.importing import import_engine_scene, load_for_import
    from tasks.models import Project

    if source == "synthetic":
        scene = make_scene(SyntheticConfig(seed=0, n_frames=frames))
        scene.scene_id = "synthetic-0-poseless"
        for f in scene.frames:
            f.pose = None
    elif source == "aimotive":
        (scene,) = load_for_import(aimotive_dir())
        scene.frames = scene.frames[:frames]
    else:
        raise ValueError(source)
    assert not scene.has_poses
    project_row, _ = Project.objects.get_or_create(name=project)
    return import_engine_scene(project_row, scene).scene


def carry_tracks(scene, start: int = 0, steps: int = FRAMES - 1, n: int = 3, min_points: int = 40) -> list:
    """The reference boxes (rows) on frame ``start`` of up to ``n`` vehicles best seen there that have a
    reference box on each of the ``steps`` frames after it: the objects a carry test starts from."""
    from sane.boxes import points_in_box
    from tasks.actions.frames import load_frame_points
    from tasks.models import ReferenceBox

    frame = scene.frames.get(index=start)
    points = load_frame_points(frame)[:, :3].astype(np.float64)
    later = [set(ReferenceBox.objects.filter(frame__scene=scene, frame__index=start + k)
                 .values_list("track_id", flat=True)) for k in range(1, steps + 1)]
    rows = [r for r in ReferenceBox.objects.filter(frame=frame, class_name__in=VEHICLES).order_by("pk")
            if all(r.track_id in s for s in later)]
    counted = [(int(points_in_box(points, r.as_array()).sum()), r) for r in rows]
    counted = [(c, r) for c, r in counted if c >= min_points]
    counted.sort(key=lambda cr: (-cr[0], cr[1].pk))
    return [r for _, r in counted[:n]]
