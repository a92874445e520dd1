"""KITTI exports a project manager relies on (issue 17): a tracking export keeps Tr_imu_velo, so put
beside its velodyne/ and oxts/ it re-imports with the same poses; a whole-project export with one scene
that has no camera calibration writes the others and lists what it skipped."""

from __future__ import annotations

import csv
import io
import json
import shutil

import numpy as np
import pytest
from django.core.management import CommandError, call_command

from sane.io import read_kitti_calib, velo_from_imu
from tasks.export import export_project
from tasks.models import AnnotationTask, ConsensusBox, Frame, QAReport, ReferenceBox, Scene
from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db
SEQ = "0003"
N = 4
TR_VELO_CAM = [[0.0, -1.0, 0.0, 0.01], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27]]
C, S = np.cos(0.02), np.sin(0.02)
TR_IMU_VELO = [[C, -S, 0.0, -0.81], [S, C, 0.0, 0.32], [0.0, 0.0, 1.0, -0.80]]


def fmt(rows) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(rows, dtype=np.float64).reshape(-1))


def write_tracking_folder(root) -> None:
    """A small KITTI tracking sequence: points, one car per frame, calib with Tr_imu_velo, and oxts."""
    rng = np.random.default_rng(7)
    (root / "velodyne" / SEQ).mkdir(parents=True)
    for name in ("calib", "oxts", "label_02"):
        (root / name).mkdir()
    labels, oxts = [], []
    for n in range(N):
        ground = np.c_[rng.uniform(-20, 20, (400, 2)), np.full(400, -1.7), rng.uniform(0, 1, 400)]
        car = np.c_[rng.uniform(9.0 + n, 13.0 + n, (300, 1)), rng.uniform(-1.3, 0.3, (300, 1)),
                    rng.uniform(-1.6, -0.2, (300, 1)), rng.uniform(0, 1, (300, 1))]
        np.concatenate([ground, car]).astype(np.float32).tofile(root / "velodyne" / SEQ / f"{n:06d}.bin")
        # camera frame: x right, y down, z forward; the car 11 + n m ahead
        labels.append(f"{n} 0 Car 0 0 -1.57 500 150 700 250 1.5 1.8 4.2 0.50 1.65 {11.0 + n:.2f} -1.57")
        record = [49.0 + 1e-5 * n, 8.4 + 2e-5 * n, 115.0 + 0.01 * n, 0.01, -0.02, 0.3 + 0.01 * n] + [0.0] * 19 \
            + [4, 10, 4, 4, 0]
        oxts.append(" ".join(str(v) for v in record))
    (root / "label_02" / f"{SEQ}.txt").write_text("\n".join(labels) + "\n")
    (root / "oxts" / f"{SEQ}.txt").write_text("\n".join(oxts) + "\n")
    p2 = [[721.5, 0.0, 609.6, 44.9], [0.0, 721.5, 172.9, 0.2], [0.0, 0.0, 1.0, 0.003]]
    (root / "calib" / f"{SEQ}.txt").write_text("\n".join(
        [f"P{k}: {fmt(p2)}" for k in range(4)]
        + [f"R_rect {fmt(np.eye(3))}", f"Tr_velo_cam {fmt(TR_VELO_CAM)}", f"Tr_imu_velo {fmt(TR_IMU_VELO)}"]) + "\n")


def accept_references(scene: Scene) -> None:
    """One reviewed task over the scene whose accepted boxes are the reference boxes."""
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=scene.frame_count - 1,
                                         status=AnnotationTask.Status.REVIEWED)
    report = QAReport.objects.create(task=task, key=f"test-{scene.pk}", data={})
    ConsensusBox.objects.bulk_create([
        ConsensusBox(report=report, frame=r.frame, cluster=n, track_id=max(r.track_id, 0), class_name=r.class_name,
                     agreement=1.0, accepted=True, **ConsensusBox.geometry_kwargs(r.as_array()))
        for n, r in enumerate(ReferenceBox.objects.filter(frame__scene=scene).order_by("frame__index", "pk"))])


def poses(scene: Scene) -> np.ndarray:
    return np.array([f.pose_array() for f in Frame.objects.filter(scene=scene).order_by("index")])


@pytest.fixture
def kitti_scene(media_dir, tmp_path):
    src = tmp_path / "src"
    write_tracking_folder(src)
    call_command("import_scenes", "--project", "exp", str(src), verbosity=0, stdout=io.StringIO())
    scene = Scene.objects.get(project__name="exp")
    assert scene.has_poses and scene.frame_count == N
    accept_references(scene)
    return src, scene


def test_kitti_tracking_export_reimports_with_its_oxts_and_the_same_poses(kitti_scene, tmp_path):
    src, scene = kitti_scene
    out = tmp_path / "out"
    export_project(scene.project, "kitti-tracking", out)
    calib = read_kitti_calib(out / "calib" / f"{SEQ}.txt")
    assert np.allclose(velo_from_imu(calib)[:3], TR_IMU_VELO)  # the key the oxts need is kept
    again = tmp_path / "again"
    shutil.copytree(out / "label_02", again / "label_02")
    shutil.copytree(out / "calib", again / "calib")
    shutil.copytree(src / "velodyne", again / "velodyne")
    shutil.copytree(src / "oxts", again / "oxts")
    call_command("import_scenes", "--project", "re", str(again), verbosity=0, stdout=io.StringIO())
    back = Scene.objects.get(project__name="re")
    assert back.has_poses
    assert np.allclose(poses(back), poses(scene), atol=1e-9)
    ref = lambda s: np.array([r.as_array() for r in ReferenceBox.objects.filter(  # noqa: E731
        frame__scene=s).order_by("frame__index", "pk")])
    assert np.allclose(ref(back), ref(scene), atol=1e-6)


def test_kitti_object_calib_keeps_the_imu_transform(kitti_scene, tmp_path):
    _, scene = kitti_scene
    export_project(scene.project, "kitti-object", tmp_path / "obj")
    calib = read_kitti_calib(tmp_path / "obj" / "calib" / "000000.txt")
    assert np.allclose(velo_from_imu(calib)[:3], TR_IMU_VELO)


def test_whole_project_export_skips_an_uncalibrated_scene_and_lists_it(kitti_scene, tmp_path, capsys):
    _, scene = kitti_scene
    call_command("import_scenes", "--project", "exp", synthetic=1, synthetic_frames=2, stdout=io.StringIO())
    bare = Scene.objects.get(project__name="exp", layout="synthetic")
    accept_references(bare)
    Frame.objects.filter(scene=bare).update(calib=None)
    out = tmp_path / "out"
    call_command("export_labels", "--project", "exp", "--format", "kitti-tracking", "--out", str(out))
    captured = capsys.readouterr()
    line = json.loads(captured.out.strip().splitlines()[-1])
    assert line["skipped"] == [bare.name] and line["frames"] == N
    assert f"skipped {bare.name}: " in captured.err and "no camera calibration" in captured.err
    assert sorted(p.name for p in (out / "label_02").iterdir()) == [f"{SEQ}.txt"]
    rows = list(csv.DictReader((out / "skipped.csv").open()))
    assert [r["scene"] for r in rows] == [bare.name] and "calibration" in rows[0]["reason"]
    summary = export_project(scene.project, "kitti-object", tmp_path / "obj")
    assert [s["scene"] for s in summary["skipped"]] == [bare.name] and summary["frames"] == N
    # a scene asked for by name is written or the export fails, before any file
    with pytest.raises(CommandError, match="calibration"):
        call_command("export_labels", "--project", "exp", "--format", "kitti-tracking", "--out",
                     str(tmp_path / "named"), "--scene", bare.name)
    assert not (tmp_path / "named").exists()
