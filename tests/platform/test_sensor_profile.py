"""The scene's sensor profile: measured at import (all or nothing), shown on the admin page, measured
again for older scenes, and handed to every one-click context the platform builds."""

from __future__ import annotations

import numpy as np
import pytest
from django.core.files.storage import default_storage
from django.core.management import CommandError, call_command
from django.urls import reverse

from sane.errors import InputError
from sane.oneclick.store import context_from_bytes
from sane.sensor import PROFILE_VERSION
from sane.synthetic import SyntheticConfig, make_scene
from tasks.actions import annotation as act
from tasks.actions.annotation import contexts
from tasks.actions.frames import load_frame_points
from tasks.actions.importing import import_engine_scene, import_scenes
from tasks.actions.sensor import scene_sensor
from tasks.models import Frame, Project, Scene
from tests.platform.fixtures import media_dir, stored_files  # noqa: F401

pytestmark = pytest.mark.django_db

_engine_scene = {}


def _synthetic():
    if "scene" not in _engine_scene:
        _engine_scene["scene"] = make_scene(SyntheticConfig(seed=2, n_frames=2))
    return _engine_scene["scene"]


@pytest.fixture
def imported(media_dir):
    act.clear_context_cache()
    result = import_engine_scene(Project.objects.create(name="p"), _synthetic())
    yield result.scene
    act.clear_context_cache()


def test_the_import_measures_the_sensor(imported):
    data = Scene.objects.get(pk=imported.pk).sensor_profile
    assert data["version"] == PROFILE_VERSION
    p = scene_sensor(imported)
    assert p.beams == 64 and p.frames == 2  # the synthetic HDL-64E
    assert p.mounting_height == pytest.approx(1.73, abs=0.1)  # this seed's road bumps 8 cm below the sensor's
    assert p.elevation_top_deg == pytest.approx(2.0, abs=0.15)
    assert p.elevation_bottom_deg == pytest.approx(-24.8, abs=0.15)


def test_the_admin_page_shows_it(imported, admin_client):
    page = admin_client.get(reverse("admin:tasks_scene_change", args=[imported.pk])).content.decode()
    for text in ("64 rings", "+2.0° to -24.8°", "m above the road", "360° (a full turn)", "0..1 scale",
                 "no sign of it", "points per frame"):
        assert text in page, text
    assert 'name="sensor_profile"' not in page  # measured, never typed in


def test_a_failed_measurement_stores_nothing(media_dir, monkeypatch):
    project = Project.objects.create(name="p")

    def broken(points):
        raise InputError("the profile cannot be measured")

    monkeypatch.setattr("tasks.actions.importing.profile_of_points", broken)
    [result] = import_scenes(project, [_synthetic()])
    assert "cannot be measured" in result.error and result.scene is None
    assert not Scene.objects.exists() and not Frame.objects.exists()
    assert stored_files(media_dir) == []


def test_scenes_imported_before_are_measured_by_the_admin_action(imported, admin_client):
    frame = imported.frames.get(index=0)
    contexts.load_or_build_context(frame)  # a stored context, built with the profile it had
    assert default_storage.exists(contexts.context_storage_name(frame))
    Scene.objects.filter(pk=imported.pk).update(sensor_profile=None)
    url = reverse("admin:tasks_scene_change", args=[imported.pk])
    assert "not measured" in admin_client.get(url).content.decode()
    res = admin_client.post(reverse("admin:tasks_scene_changelist"),
                            {"action": "measure_sensor", "_selected_action": [imported.pk]}, follow=True)
    assert "64 beams" in res.content.decode()
    assert scene_sensor(Scene.objects.get(pk=imported.pk)).beams == 64
    assert "64 rings" in admin_client.get(url).content.decode()
    assert not default_storage.exists(contexts.context_storage_name(frame))  # rebuilt with the new profile


def test_the_measure_sensors_command(imported, capsys):
    stale = {**imported.sensor_profile, "version": PROFILE_VERSION - 1}  # an older engine's
    Scene.objects.filter(pk=imported.pk).update(sensor_profile=stale)
    assert scene_sensor(Scene.objects.get(pk=imported.pk)) is None  # the assists read the frames then
    call_command("measure_sensors", "--missing")
    assert scene_sensor(Scene.objects.get(pk=imported.pk)).beams == 64
    assert "64 beams" in capsys.readouterr().out
    call_command("measure_sensors", "--missing")  # nothing left to measure
    assert capsys.readouterr().out == ""
    with pytest.raises(CommandError, match="no scene"):
        call_command("measure_sensors", "--scene", str(imported.pk + 99))


def test_a_reimport_measures_a_scene_that_has_none(imported):
    Scene.objects.filter(pk=imported.pk).update(sensor_profile=None)
    result = import_engine_scene(imported.project, _synthetic())
    assert not result.created and result.scene.pk == imported.pk
    assert scene_sensor(Scene.objects.get(pk=imported.pk)).beams == 64


def test_contexts_are_built_with_the_scenes_profile(imported):
    profile = {**imported.sensor_profile, "ring_spacing_deg": 2.0}  # a spacing no frame of it shows
    Scene.objects.filter(pk=imported.pk).update(sensor_profile=profile)
    frame = Frame.objects.get(scene=imported, index=1)
    ctx = contexts.load_or_build_context(frame, store=False)
    assert ctx.sensor is not None and ctx.sensor.ring_spacing_deg == 2.0
    assert ctx.ring_spacing == pytest.approx(np.deg2rad(2.0))
    Scene.objects.filter(pk=imported.pk).update(sensor_profile=None)  # none: read from the frame, as before
    own = contexts.load_or_build_context(Frame.objects.get(pk=frame.pk), store=False)
    assert own.sensor is None and 0 < np.rad2deg(own.ring_spacing) < 1.0


def test_precompute_stores_contexts_built_with_the_profile(imported, admin_client):
    admin_client.post(reverse("admin:tasks_scene_changelist"),
                      {"action": "precompute", "_selected_action": [imported.pk]})
    frame = Frame.objects.get(scene=imported, index=0)
    assert frame.segmentation_file
    with default_storage.open(contexts.context_storage_name(frame), "rb") as fh:
        ctx = context_from_bytes(fh.read(), load_frame_points(frame))
    assert ctx.sensor == scene_sensor(imported)


def test_real_kitti_import_measures_the_hdl64e(kitti_object_dir, media_dir):
    call_command("import_scenes", "--project", "p", str(kitti_object_dir), verbosity=0)
    p = scene_sensor(Scene.objects.get())
    assert p.beams == 64 and p.mounting_height == pytest.approx(1.73, abs=0.1)
    assert p.frames == 5  # a few frames, spread over the scene's 10


def test_measure_scene_needs_frames(media_dir):
    from tasks.actions.sensor import measure_scene

    scene = Scene.objects.create(project=Project.objects.create(name="p"), name="s", source="x", layout="json",
                                 source_key="k")
    with pytest.raises(InputError, match="no frames"):
        measure_scene(scene)
