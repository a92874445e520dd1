"""Export of accepted labels: the engine's readers read the files back to the same boxes.

On ``qa_scene`` (real KITTI or synthetic, see ``scene_source``); comparing with KITTI's own label files
takes the real data."""

from __future__ import annotations

import csv
import io
import json
import zipfile

import numpy as np
import pytest
from django.core.management import CommandError, call_command
from django.urls import reverse

from sane.io import read_json_scene, read_kitti_calib, read_kitti_object_labels, read_kitti_tracking_labels
from sane.iou import bev_iou_paired
from sane.qa import score_boxes
from tasks.actions.frames import load_frame_points
from tasks.actions.qa import accept_boxes, fix_box, run_task_qa
from tasks.export import calibration_of, export_project
from tasks.models import AnnotationTask, Assignment, Box, ConsensusBox, Frame, QAReport
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import kitti_qa_scene, qa_scene  # noqa: F401

pytestmark = pytest.mark.django_db


def _accepted(scene):
    """{frame index: (N, 7) accepted boxes, classes, track ids} sorted by box x then y."""
    out = {}
    for cb in ConsensusBox.objects.filter(report__task__scene=scene, accepted=True).order_by("frame__index"):
        out.setdefault(cb.frame.index, []).append((cb.as_array(), cb.class_name, cb.track_id))
    return out


def _sequence(index_text: str, scene) -> str:
    """The sequence name a kitti-tracking export gave ``scene``, from its scenes.csv (a numeric scene name is
    kept, others are numbered)."""
    return next(r["sequence"] for r in csv.DictReader(io.StringIO(index_text)) if r["scene"] == scene.name)


def _sorted(boxes, classes, tids=None):
    order = np.lexsort((boxes[:, 1], boxes[:, 0])) if len(boxes) else np.zeros(0, int)
    return boxes[order], [classes[i] for i in order], None if tids is None else np.asarray(tids)[order]


def accept_and_fix(qa):
    """Run QA on the scene's task, accept the majority, and make one reviewer fix (so the export is not just
    the consensus)."""
    run_task_qa(qa["task"].pk)
    report = QAReport.objects.get(task=qa["task"])
    accept_boxes(report)
    box = report.boxes.filter(accepted=True, frame__index=2).first()
    fix_box(box, box.as_array() + [0.2, -0.1, 0, 0.1, 0, 0, 0.05], "Car", 77)
    return qa


@pytest.fixture
def accepted(qa_scene):
    return accept_and_fix(qa_scene)


def test_kitti_tracking_export_reads_back_to_the_same_boxes(accepted, tmp_path):
    scene = accepted["scene"]
    call_command("export_labels", "--project", "qa", "--format", "kitti-tracking", "--out", str(tmp_path),
                 verbosity=0)
    seq = _sequence((tmp_path / "scenes.csv").read_text(), scene)
    calib = read_kitti_calib(tmp_path / "calib" / f"{seq}.txt")
    frame0 = Frame.objects.get(scene=scene, index=0)
    ours = calibration_of(frame0)
    np.testing.assert_allclose(calib.rect_from_velo, ours.rect_from_velo, atol=1e-12)
    np.testing.assert_allclose(calib.P2, ours.P2, atol=1e-12)
    read = read_kitti_tracking_labels(tmp_path / "label_02" / f"{seq}.txt", calib)
    want = _accepted(scene)
    assert sorted(read) == sorted(want)  # every frame with an accepted box, and only those
    mapping = {}
    for f, rows in want.items():
        boxes = np.array([r[0] for r in rows])
        wb, wc, wt = _sorted(boxes, [r[1] for r in rows], [r[2] for r in rows])
        gb, gc, gt = _sorted(read[f].boxes, read[f].classes, read[f].track_ids)
        np.testing.assert_allclose(gb, wb, atol=1e-7)
        assert gc == wc
        for a, b in zip(wt, gt):  # track ids are renumbered one-to-one
            assert mapping.setdefault(int(a), int(b)) == int(b)
    assert len(set(mapping.values())) == len(mapping)
    assert "DontCare" not in {c for lab in read.values() for c in lab.classes}
    assert any(len(lab.dontcare) for lab in read.values())  # the frames' DontCare regions come along
    # the exported consensus is close to the scene's reference labels
    refs = {f: np.array([b for _, _, b in rows]).reshape(-1, 7) for f, rows in accepted["refs_by_frame"].items()}
    ious = np.concatenate([score_boxes(read[f].boxes, refs[f]) for f in read])
    assert ious.mean() > 0.8


def test_kitti_tracking_export_is_close_to_kittis_own_labels(kitti_qa_scene, kitti_tracking_dir, tmp_path):
    scene = accept_and_fix(kitti_qa_scene)["scene"]
    export_project(scene.project, "kitti-tracking", tmp_path)
    assert _sequence((tmp_path / "scenes.csv").read_text(), scene) == scene.name  # KITTI's sequence number kept
    calib = read_kitti_calib(tmp_path / "calib" / f"{scene.name}.txt")
    read = read_kitti_tracking_labels(tmp_path / "label_02" / f"{scene.name}.txt", calib)
    kitti = read_kitti_tracking_labels(kitti_tracking_dir / "training" / "label_02" / f"{scene.name}.txt", calib)
    assert read and set(read) <= set(kitti)
    ious = np.concatenate([score_boxes(read[f].boxes, kitti[f].boxes) for f in read])
    assert ious.mean() > 0.8


def test_kitti_object_export_reads_back(accepted, tmp_path):
    scene = accepted["scene"]
    summary = export_project(scene.project, "kitti-object", tmp_path)
    want = _accepted(scene)
    assert summary["frames"] == 12 and summary["boxes"] == sum(len(v) for v in want.values())
    index = (tmp_path / "frames.csv").read_text().splitlines()
    assert index[0].startswith("file,scene") and len(index) == 13
    for frame in Frame.objects.filter(scene=scene).order_by("index"):
        name = f"{int(frame.frame_id):06d}"
        calib = read_kitti_calib(tmp_path / "calib" / f"{name}.txt")
        lab = read_kitti_object_labels(tmp_path / "label_2" / f"{name}.txt", calib)
        rows = want.get(frame.index, [])
        if not rows:
            assert len(lab) == 0
            continue
        wb, wc, _ = _sorted(np.array([r[0] for r in rows]), [r[1] for r in rows])
        gb, gc, _ = _sorted(lab.boxes, lab.classes)
        np.testing.assert_allclose(gb, wb, atol=1e-7)
        assert gc == wc


def test_json_export_reads_back_with_points(accepted, tmp_path):
    scene = accepted["scene"]
    summary = export_project(scene.project, "json", tmp_path)
    assert summary["scenes"][0]["file"] == f"{scene.name}.json"
    engine = read_json_scene(tmp_path / f"{scene.name}.json")
    want = _accepted(scene)
    assert len(engine.frames) == 12
    for ef in engine.frames:
        rows = want.get(ef.index, [])
        wb, wc, wt = _sorted(np.array([r[0] for r in rows]).reshape(-1, 7), [r[1] for r in rows], [r[2] for r in rows])
        gb, gc, _ = _sorted(ef.labels.boxes, ef.labels.classes, ef.labels.track_ids)
        np.testing.assert_allclose(gb, wb, atol=1e-12)
        assert gc == wc
    frame = Frame.objects.get(scene=scene, index=4)
    np.testing.assert_array_equal(engine.frames[4].points, load_frame_points(frame))
    assert engine.frames[4].calib is not None and engine.frames[4].pose is not None


def test_tracks_continue_across_task_boundaries(qa_scene, tmp_path):
    """The scene split in two tasks: a car keeps one track id across the boundary."""
    task = qa_scene["task"]
    AnnotationTask.objects.filter(pk=task.pk).update(frame_end=5, gold_frames=[0, 3])
    second = AnnotationTask.objects.create(scene=task.scene, frame_start=6, frame_end=11, gold_frames=[6, 9],
                                           assignments_wanted=3)
    for a in qa_scene["assignments"].values():
        b = Assignment.objects.create(task=second, annotator=a.annotator, status=Assignment.Status.SUBMITTED)
        Box.objects.filter(assignment=a, frame__index__gte=6).update(assignment=b)
    for t in (task.pk, second.pk):
        run_task_qa(t)
        accept_boxes(QAReport.objects.get(task_id=t))
    export_project(task.scene.project, "kitti-tracking", tmp_path)
    scene = qa_scene["scene"]
    seq = _sequence((tmp_path / "scenes.csv").read_text(), scene)
    calib = read_kitti_calib(tmp_path / "calib" / f"{seq}.txt")
    read = read_kitti_tracking_labels(tmp_path / "label_02" / f"{seq}.txt", calib)
    # follow each reference track: its exported boxes (matched by IoU) carry one track id in each task, and
    # one over both when the track is seen in the boundary frames 5 and 6 (the export links tracks there; a
    # track unseen in frame 5 or 6, as an occluded one, starts a new id after the boundary)
    crossing = 0
    for track in {t for rows in qa_scene["refs_by_frame"].values() for t, _, _ in rows}:
        ids: dict[int, int] = {}  # frame -> exported track id
        for f, rows in qa_scene["refs_by_frame"].items():
            for t, _, box in rows:
                if t != track or f not in read:
                    continue
                iou = bev_iou_paired(read[f].boxes, np.repeat(box[None], len(read[f]), axis=0))
                if iou.size and iou.max() > 0.5:
                    ids[f] = int(read[f].track_ids[int(np.argmax(iou))])
        for side in ({i for f, i in ids.items() if f <= 5}, {i for f, i in ids.items() if f >= 6}):
            assert len(side) <= 1, f"reference track {track} split into exported tracks {side} in one task"
        if {5, 6} <= set(ids):
            assert len(set(ids.values())) == 1, f"reference track {track} split into exported tracks {ids}"
            crossing += 1
    assert crossing >= 1  # at least one track is seen on both sides of the boundary


def test_nothing_accepted_exports_nothing(qa_scene, tmp_path, capsys):
    run_task_qa(qa_scene["task"].pk)
    call_command("export_labels", "--project", "qa", "--format", "kitti-tracking", "--out", str(tmp_path / "o"))
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["boxes"] == 0
    assert not (tmp_path / "o" / "label_02").exists()


def test_missing_calibration_refuses_kitti_before_writing(accepted, tmp_path):
    Frame.objects.filter(scene=accepted["scene"], index=7).update(calib=None)
    with pytest.raises(CommandError, match="calibration"):
        call_command("export_labels", "--project", "qa", "--format", "kitti-object", "--out", str(tmp_path / "o"))
    assert not (tmp_path / "o").exists()
    export_project(accepted["scene"].project, "json", tmp_path / "j")  # JSON needs no calibration
    assert (tmp_path / "j" / f"{accepted['scene'].name}.json").is_file()
    with pytest.raises(CommandError, match="no project"):
        call_command("export_labels", "--project", "nope", "--format", "json", "--out", str(tmp_path))


@pytest.mark.urls("tests.platform.test_review")
def test_admin_export_answers_with_a_zip(admin_client, accepted):
    res = admin_client.get(reverse("admin:tasks_qareport_export"))
    assert res.status_code == 200
    project = accepted["scene"].project
    res = admin_client.post(reverse("admin:tasks_qareport_export"), {"project": project.pk, "format": "kitti-tracking"})
    assert res.status_code == 200 and res["Content-Type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(res.content))
    assert "scenes.csv" in archive.namelist()
    seq = _sequence(archive.read("scenes.csv").decode(), accepted["scene"])
    assert f"label_02/{seq}.txt" in archive.namelist() and f"calib/{seq}.txt" in archive.namelist()
    report = QAReport.objects.get()
    res = admin_client.post(reverse("admin:tasks_qareport_changelist"),
                            {"action": "export_kitti_object", "_selected_action": [report.pk]})
    assert res["Content-Type"] == "application/zip"
    assert "label_2/000000.txt" in zipfile.ZipFile(io.BytesIO(res.content)).namelist()
