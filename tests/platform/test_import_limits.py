"""Import limits: a huge point file or a JSON scene naming files outside its folder is refused before
anything is read whole, and nothing of it is stored."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from django.core.management import CommandError, call_command

from sane.errors import InputError
from sane.io import load_dataset, write_points
from tasks.actions.importing import import_engine_scene, import_limits
from tasks.models import Frame, Project, ReferenceBox, Scene
from tests.engine.test_io_limits import _scene_file
from tests.platform.fixtures import media_dir, stored_files  # noqa: F401

pytestmark = pytest.mark.django_db

BIG = 300 * 1024 * 1024  # all zeros: 19,660,800 KITTI points


def _pts(n=200, seed=0):
    return np.random.default_rng(seed).random((n, 4)).astype(np.float32)


def _write(path, points):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_points(path, points)


def _nothing_stored(media_dir):
    assert Scene.objects.count() == 0 and Frame.objects.count() == 0 and ReferenceBox.objects.count() == 0
    assert stored_files(media_dir) == []


def _import(*args):
    call_command("import_scenes", "--project", "p", *map(str, args), verbosity=0)


def test_sparse_300mb_bin_is_refused_fast_and_leaves_nothing(tmp_path, media_dir):
    velo = tmp_path / "data" / "velodyne"
    _write(velo / "000000.bin", _pts())  # a good frame first: it must not land either
    with open(velo / "000001.bin", "wb") as f:
        f.truncate(BIG)  # sparse: no disk cost
    start = time.perf_counter()
    with pytest.raises(CommandError) as exc:
        _import(tmp_path / "data")
    assert time.perf_counter() - start < 5.0
    message = str(exc.value)
    assert "000001.bin" in message
    assert "has 19,660,800 points, more than the limit of 2,000,000 (SANE_MAX_POINTS_PER_FRAME)" in message
    _nothing_stored(media_dir)


@pytest.mark.parametrize("entry, reason", [
    ("/etc/passwd", "'points' entry '/etc/passwd' is an absolute path"),
    ("../x.bin", "'points' entry '../x.bin' climbs out with '..'"),
    ("link.bin", "'points' entry 'link.bin' resolves outside the scene's folder"),
])
def test_json_scene_naming_files_outside_is_refused(tmp_path, media_dir, entry, reason):
    _write(tmp_path / "x.bin", _pts())
    folder = tmp_path / "scene"
    _write(folder / "ok.bin", _pts(seed=1))
    os.symlink(tmp_path / "x.bin", folder / "link.bin")
    path = _scene_file(folder, "ok.bin", entry)
    with pytest.raises(CommandError) as exc:
        _import(path)
    assert str(path) in str(exc.value) and "frame 1: " + reason in str(exc.value)
    assert "only files inside its own folder" in str(exc.value)
    with pytest.raises(CommandError, match="outside|absolute|climbs"):
        _import(folder)  # the folder holding the scene, too
    _nothing_stored(media_dir)


def test_json_scene_read_elsewhere_is_still_confined(tmp_path, media_dir):
    # a caller that read the scene with the engine's defaults (no confinement) still cannot import it
    _write(tmp_path / "x.bin", _pts())
    path = _scene_file(tmp_path / "scene", "../x.bin")
    scene = load_dataset(path)[0]
    with pytest.raises(InputError, match="outside the scene's folder"):
        import_engine_scene(Project.objects.create(name="p"), scene)
    _nothing_stored(media_dir)


def test_json_files_inside_still_import(tmp_path, media_dir):
    folder = tmp_path / "scene"
    _write(folder / "a.bin", _pts(100, 1))
    _write(folder / "deep" / "er" / "b.npy", _pts(120, 2))
    _write(folder / "store" / "c.pcd", _pts(140, 3))
    os.symlink(folder / "store" / "c.pcd", folder / "link.pcd")  # a link staying inside
    _import(_scene_file(folder, "a.bin", "deep/er/b.npy", "link.pcd"))
    scene = Scene.objects.get()
    assert scene.layout == "json" and scene.frame_count == 3
    assert list(scene.frames.order_by("index").values_list("point_count", flat=True)) == [100, 120, 140]


def test_limits_come_from_the_settings(settings):
    settings.SANE_MAX_POINTS_PER_FRAME = 123
    settings.SANE_MAX_POINT_FILE_BYTES = 4567
    limits = import_limits()
    assert (limits.max_points, limits.max_file_bytes, limits.json_inside_folder) == (123, 4567, True)
    settings.SANE_MAX_POINTS_PER_FRAME = 0
    with pytest.raises(InputError, match="SANE_MAX_POINTS_PER_FRAME must be a positive integer"):
        import_limits()


def test_small_points_limit_refuses_a_normal_frame(tmp_path, media_dir, settings):
    _write(tmp_path / "data" / "velodyne" / "000000.bin", _pts(200))
    settings.SANE_MAX_POINTS_PER_FRAME = 199
    with pytest.raises(CommandError, match=r"has 200 points, more than the limit of 199 \(SANE_MAX_POINTS_PER_FRAME\)"):
        _import(tmp_path / "data")
    _nothing_stored(media_dir)
    settings.SANE_MAX_POINTS_PER_FRAME = 200
    _import(tmp_path / "data")
    assert Frame.objects.get().point_count == 200


def test_small_points_limit_refuses_a_synthetic_frame(media_dir, settings):
    settings.SANE_MAX_POINTS_PER_FRAME = 1000
    with pytest.raises(CommandError, match=r"more than the limit of 1,000 \(SANE_MAX_POINTS_PER_FRAME\)"):
        call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "2",
                     verbosity=0)
    _nothing_stored(media_dir)


def test_small_bytes_limit_refuses_a_normal_file(tmp_path, media_dir, settings):
    _write(tmp_path / "data" / "velodyne" / "000000.bin", _pts(200))  # 3,200 bytes
    settings.SANE_MAX_POINT_FILE_BYTES = 3000
    with pytest.raises(CommandError, match=r"point file has 3,200 bytes, more than the limit of 3,000 "
                                           r"\(SANE_MAX_POINT_FILE_BYTES\)"):
        _import(tmp_path / "data")
    _nothing_stored(media_dir)
