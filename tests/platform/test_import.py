"""import_scenes: every real folder lands with the right scenes, frames and reference boxes, once.

Reading the real folders takes the real data; the import's own rules (once only, label modes) run on
synthetic scenes without it (see ``scene_source``)."""

from __future__ import annotations

import shutil
from collections import Counter

import numpy as np
import pytest
from django.core.management import CommandError, call_command

from sane.io import load_dataset
from tasks.actions.frames import load_frame_points
from tasks.models import DontCareRegion, Frame, Project, Proposal, ReferenceBox, Scene
from tests.platform.fixtures import SYNTHETIC, media_dir, stored_files  # noqa: F401

pytestmark = pytest.mark.django_db


def _classes(project):
    return Counter(ReferenceBox.objects.filter(frame__scene__project=project).values_list("class_name", flat=True))


def test_import_kitti_tracking(kitti_tracking_dir, media_dir):
    call_command("import_scenes", "--project", "p", str(kitti_tracking_dir), verbosity=0)
    project = Project.objects.get(name="p")
    scenes = {s.name: s for s in project.scenes.all()}
    assert sorted(s.frame_count for s in scenes.values()) == [5, 12]
    assert all(s.has_poses and s.layout == "kitti-tracking" for s in scenes.values())
    counts = _classes(project)
    assert counts["Van"] == 19 and counts["Cyclist"] == 12 and counts["Pedestrian"] == 6 and counts["Car"] == 6
    assert "DontCare" not in counts
    assert DontCareRegion.objects.filter(frame__scene__project=project).exists()
    frame = Frame.objects.filter(scene__project=project).first()
    assert np.asarray(frame.pose).shape == (4, 4)
    assert frame.payload_bytes <= 1_000_000 and frame.point_count > 100_000


def test_import_matches_engine_and_stores_points_exactly(kitti_object_dir, media_dir):
    call_command("import_scenes", "--project", "p", str(kitti_object_dir), verbosity=0)
    engine = load_dataset(kitti_object_dir)[0]
    scene = Scene.objects.get()
    assert scene.frame_count == len(engine.frames) == 10
    for f_engine, f_row in zip(engine.frames, scene.frames.order_by("index")):
        assert f_row.reference_boxes.count() == len(f_engine.labels)
        np.testing.assert_array_equal(load_frame_points(f_row), f_engine.points[:, :4])
    first = scene.frames.get(index=0).reference_boxes.order_by("id")
    np.testing.assert_allclose(np.array([b.as_array() for b in first]), engine.frames[0].labels.boxes, atol=1e-9)


def test_import_nuscenes_json(nuscenes_dir, media_dir):
    call_command("import_scenes", "--project", "p", str(nuscenes_dir), verbosity=0)
    scene = Scene.objects.get()
    assert scene.layout == "json" and scene.frame_count == 1
    assert ReferenceBox.objects.count() == 69


def test_reimport_is_a_no_op(scene_source, media_dir):
    # the KITTI tracking folder, or a synthetic scene made afresh each time (same seed, same data)
    source = ["--synthetic", "1", "--synthetic-frames", "2"] if scene_source == SYNTHETIC else [str(scene_source)]
    call_command("import_scenes", "--project", "p", *source, verbosity=0)
    before = (Scene.objects.count(), Frame.objects.count(), ReferenceBox.objects.count(), len(stored_files(media_dir)))
    assert before[0] >= 1 and before[2] > 0
    call_command("import_scenes", "--project", "p", *source, verbosity=0)
    after = (Scene.objects.count(), Frame.objects.count(), ReferenceBox.objects.count(), len(stored_files(media_dir)))
    assert before == after


@pytest.fixture
def small_source(scene_source, request) -> tuple[list[str], int]:
    """import_scenes arguments of one small scene and its frame count: the KITTI object folder, or 2 synthetic
    frames."""
    if scene_source == SYNTHETIC:
        return ["--synthetic", "1", "--synthetic-frames", "2"], 2
    return [str(request.getfixturevalue("kitti_object_dir"))], 10


def test_labels_as_proposals_or_ignored(small_source, media_dir):
    source, frames = small_source
    call_command("import_scenes", "--project", "a", "--labels", "proposals", *source, verbosity=0)
    assert Proposal.objects.count() > 0 and ReferenceBox.objects.count() == 0
    call_command("import_scenes", "--project", "b", "--labels", "ignore", *source, verbosity=0)
    assert Scene.objects.filter(project__name="b").get().frames.count() == frames
    assert Proposal.objects.filter(frame__scene__project__name="b").count() == 0 and ReferenceBox.objects.count() == 0


def test_broken_folder_leaves_nothing(kitti_object_dir, media_dir, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(kitti_object_dir / "training", broken / "training")
    victim = broken / "training" / "velodyne" / "000005.bin"
    victim.write_bytes(victim.read_bytes()[:1001])  # not a whole number of points
    with pytest.raises(CommandError, match="000005.bin"):
        call_command("import_scenes", "--project", "p", str(broken), verbosity=0)
    assert Scene.objects.count() == 0 and Frame.objects.count() == 0 and ReferenceBox.objects.count() == 0
    assert stored_files(media_dir) == []


def test_unreadable_path_is_a_command_error(tmp_path, media_dir):
    with pytest.raises(CommandError, match="cannot read"):
        call_command("import_scenes", "--project", "p", str(tmp_path), verbosity=0)
    with pytest.raises(CommandError):
        call_command("import_scenes", "--project", "p", verbosity=0)


def test_synthetic_import(media_dir):
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "3", verbosity=0)
    scene = Scene.objects.get()
    assert scene.layout == "synthetic" and scene.frame_count == 3 and scene.has_poses
    assert ReferenceBox.objects.filter(frame__scene=scene).exists()
