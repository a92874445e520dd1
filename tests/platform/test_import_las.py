"""Importing LAS/LAZ: a sane-scene JSON whose frames are .laz files and a folder of .laz revolutions
land like any other scene; a broken .laz frame stops its scene with the file named, storing nothing."""

from __future__ import annotations

import numpy as np
import pytest
from django.core.management import CommandError, call_command

from sane.io import read_points, write_points
from tasks.actions.frames import load_frame_points
from tasks.models import Frame, ReferenceBox, Scene
from tests.engine.test_io_las import laz_scene
from tests.platform.fixtures import media_dir, stored_files  # noqa: F401

pytestmark = pytest.mark.django_db


def _import(path):
    call_command("import_scenes", "--project", "p", str(path), verbosity=0)


def test_import_a_sane_scene_of_laz_frames(tmp_path, media_dir):
    laz_scene(tmp_path / "drive")
    _import(tmp_path / "drive")
    scene = Scene.objects.get()
    assert scene.layout == "json" and scene.frame_count == 3 and not scene.has_poses
    assert ReferenceBox.objects.filter(frame__scene=scene, class_name="Car", track_id=7).count() == 3
    for row in scene.frames.order_by("index"):
        expected = read_points(tmp_path / "drive" / "points" / f"{row.frame_id}.laz")
        np.testing.assert_array_equal(load_frame_points(row), expected)
        assert row.point_count == 400 and row.payload_bytes > 0
    _import(tmp_path / "drive")  # the same data again: nothing new
    assert Scene.objects.count() == 1 and Frame.objects.count() == 3


def test_import_a_folder_of_laz_revolutions(tmp_path, media_dir):
    folder = tmp_path / "revolutions"
    folder.mkdir()
    for k in range(2):
        rng = np.random.default_rng(k)
        write_points(folder / f"frame_{k:07d}.laz",
                     np.column_stack([rng.uniform(-40, 40, (300, 3)), rng.uniform(0, 1, 300)]))
    _import(folder)
    scene = Scene.objects.get()
    assert scene.layout == "points" and scene.name == "revolutions" and scene.frame_count == 2
    assert list(scene.frames.order_by("index").values_list("frame_id", flat=True)) == \
        ["frame_0000000", "frame_0000001"]
    assert ReferenceBox.objects.count() == 0


def test_a_broken_laz_frame_stores_nothing(tmp_path, media_dir):
    laz_scene(tmp_path / "drive")
    bad = tmp_path / "drive" / "points" / "000002.laz"
    bad.write_bytes(bad.read_bytes()[:-200])
    with pytest.raises(CommandError) as err:
        _import(tmp_path / "drive")
    assert "000002.laz" in str(err.value)
    assert Scene.objects.count() == 0 and Frame.objects.count() == 0 and stored_files(media_dir) == []
