"""QA on the platform: three simulated workers on a 12-frame scene (KITTI tracking sequence 0000 where the
real data is, else a synthetic one), one of them careless.

The report's figures must equal ``sane.qa`` computed directly on the same boxes, the careless
worker must come last, running QA twice must change nothing, and trust must follow the scores.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json

import numpy as np
import pytest
from django.core.management import call_command

from sane.metrics import summarize_ious
from sane.qa import aggregate
from tasks.actions.qa import accept_boxes, run_task_qa
from tasks.models import (
    AnnotationEvent,
    AnnotationTask,
    Annotator,
    Assignment,
    Box,
    ConsensusBox,
    QAReport,
    ReferenceBox,
    Scene,
)
from tasks.qa import is_complete
from tasks.reports import build_report
from tasks.timing import IDLE_AFTER_S, active_seconds, annotation_time
from tests.platform.fixtures import import_test_scenes, media_dir  # noqa: F401
from workers.models import TrustChange, Worker

GOOD = dict(pos=0.04, size=0.03, yaw=0.01, miss=0.0, spurious=0, switch=False, seconds=10.0)
CARELESS = dict(pos=0.45, size=0.25, yaw=0.12, miss=0.3, spurious=2, switch=True, seconds=4.0)
PROFILES = (("alice", GOOD), ("bob", GOOD), ("carl", CARELESS))
GOLD = [0, 3, 6, 9]
T0 = dt.datetime(2026, 1, 5, 9, 0, tzinfo=dt.UTC)


def simulate(refs_by_frame: dict, profile: dict, rng: np.random.Generator, offset: int) -> list[tuple]:
    """(frame, track, class, box) of one simulated worker: reference plus seeded noise."""
    longest = max({t for rows in refs_by_frame.values() for t, _, _ in rows},
                  key=lambda t: sum(t == r[0] for rows in refs_by_frame.values() for r in rows))
    frames = sorted(refs_by_frame)
    out = []
    for f in frames:
        for track, cls, box in refs_by_frame[f]:
            if rng.random() < profile["miss"]:
                continue
            b = np.array(box, dtype=np.float64)
            b[:2] += rng.normal(0, profile["pos"], 2)
            b[2] += rng.normal(0, profile["pos"] / 2)
            b[3:6] = np.maximum(b[3:6] + rng.normal(0, profile["size"], 3), 0.2)
            b[6] = np.mod(b[6] + rng.normal(0, profile["yaw"]) + np.pi, 2 * np.pi) - np.pi
            tid = offset + track
            if profile["switch"] and track == longest and f >= frames[len(frames) // 2]:
                tid += 50  # an ID switch half-way along the longest track
            out.append((f, tid, cls, b))
    for k in range(profile["spurious"]):
        box = np.array([25.0, -15.0 + 4 * k, -1.0, 4.0, 1.7, 1.5, 0.2])  # where nothing is
        out.append((frames[2 * k + 1], offset + 90 + k, "Car", box))
    return out


@pytest.fixture
def qa_scene(scene_source, media_dir, db):
    """A 12-frame scene with reference boxes, one task and three submitted assignments (``make_qa_scene``)."""
    return make_qa_scene(scene_source)


@pytest.fixture
def kitti_qa_scene(kitti_tracking_dir, media_dir, db):
    """``qa_scene`` on the real KITTI sequence whatever ``scene_source`` says, for tests about KITTI's own labels."""
    return make_qa_scene(kitti_tracking_dir)


def make_qa_scene(source) -> dict:
    """Import ``source`` (the KITTI tracking folder: its 12-frame sequence is taken; or a 12-frame synthetic
    scene), then one task over its 12 frames, gold frames ``GOLD``, and three submitted assignments."""
    import_test_scenes(source, "qa", frames=12)
    scene = Scene.objects.filter(project__name="qa").order_by("-frame_count").first()
    assert scene.frame_count == 12
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=11, gold_frames=GOLD,
                                         assignments_wanted=3, status=AnnotationTask.Status.PUBLISHED)
    frames = {f.index: f for f in scene.frames.all()}
    refs_by_frame: dict = {i: [] for i in frames}
    for r in ReferenceBox.objects.filter(frame__scene=scene).select_related("frame").order_by("frame__index", "pk"):
        refs_by_frame[r.frame.index].append((r.track_id, r.class_name, r.as_array()))
    rng = np.random.default_rng(20260105)
    subs, assignments = {}, {}
    for n, (name, profile) in enumerate(PROFILES):
        worker = Worker.objects.create(external_id=name, display_name=name)
        a = Assignment.objects.create(task=task, annotator=worker.annotator, status=Assignment.Status.SUBMITTED,
                                      tool_config="all", submitted_at=T0)
        items = simulate(refs_by_frame, profile, rng, offset=100 * (n + 1))
        clock = T0
        for f, tid, cls, box in items:
            row = Box.objects.create(assignment=a, frame=frames[f], track_id=tid, class_name=cls,
                                     source=Box.Source.MANUAL, **Box.geometry_kwargs(box))
            AnnotationEvent.objects.create(assignment=a, frame=frames[f], box=row, kind="box_create", client_time=clock)
            AnnotationEvent.objects.create(assignment=a, frame=frames[f], box=row, kind="box_edit",
                                           client_time=clock + dt.timedelta(seconds=profile["seconds"]))
            clock += dt.timedelta(seconds=profile["seconds"] + 3)
        subs[str(a.pk)] = items
        assignments[name] = a
    reference = [(f, t, c, b) for f in GOLD for t, c, b in refs_by_frame[f]]
    return {"scene": scene, "task": task, "subs": subs, "assignments": assignments, "reference": reference,
            "frames": frames, "refs_by_frame": refs_by_frame}


def direct(qa_scene):
    """sane.qa on the simulated boxes themselves (not read back from the database)."""
    trust = {w: 0.5 for w in qa_scene["subs"]}  # every new worker's trust
    return aggregate(qa_scene["subs"], reference=qa_scene["reference"], trust=trust, gold_frames=GOLD)


@pytest.mark.django_db
def test_report_agrees_with_engine_and_ranks_careless_last(qa_scene):
    task = qa_scene["task"]
    assert is_complete(task)
    out = run_task_qa(task.pk)
    assert not out.get("skipped")
    report = QAReport.objects.get(task=task)
    expected = direct(qa_scene)
    data = report.data
    # per assignment: the stored scores are sane.qa's
    for a in qa_scene["assignments"].values():
        a.refresh_from_db()
        w = str(a.pk)
        assert a.gold_iou == pytest.approx(expected.gold[w]["mean_iou"], abs=1e-12)
        assert a.gold_recall == pytest.approx(expected.gold[w]["recall_50"], abs=1e-12)
        assert a.agreement_iou == pytest.approx(expected.agreement[w]["mean_iou"], abs=1e-12)
        assert data["gold"][w]["ious"] == pytest.approx(expected.gold[w]["ious"], abs=1e-12)
        assert data["gold"][w]["objects"] == len(qa_scene["reference"])
    # consensus: the same clusters and boxes
    assert len(data["clusters"]) == len(expected.clusters) == ConsensusBox.objects.filter(report=report).count()
    got = sorted((c["frame"], tuple(np.round(c["box"], 9))) for c in data["clusters"])
    want = sorted((c.frame, tuple(np.round(c.box, 9))) for c in expected.clusters)
    assert got == want
    assert data["consensus_gold"]["mean_iou"] == pytest.approx(expected.consensus_gold["mean_iou"], abs=1e-12)
    # the careless worker's spurious boxes are outside the result
    carl = str(qa_scene["assignments"]["carl"].pk)
    assert data["agreement"][carl]["extra_boxes"] >= 2
    assert data["gold_tracks"][carl]["id_switches"] + data["agreement_tracks"][carl]["id_switches"] >= 1

    # Table 1 pools the three workers' per-object IoUs; the careless worker ranks last
    rep = build_report(task.scene.project)
    row = next(r for r in rep["table1"] if r["setting"] == "full (crowd)")
    pooled = summarize_ious(np.concatenate([expected.gold[w]["ious"] for w in expected.workers]))
    assert row["mean_iou"] == pytest.approx(pooled["mean_iou"], abs=1e-12)
    assert row["std_iou"] == pytest.approx(pooled["std_iou"], abs=1e-12)
    assert row["recall"] == pytest.approx(pooled["recall_50"], abs=1e-12)
    assert row["basis"] == "gold" and row["assignments"] == 3 and row["workers"] == 3
    times = [data["assignments"][w]["time"] for w in expected.workers]
    assert [t["objects"] for t in times] == [len(qa_scene["subs"][w]) for w in expected.workers]
    assert row["time_per_object"] == pytest.approx(sum(t["seconds"] for t in times) / sum(t["objects"] for t in times))
    for a in qa_scene["assignments"].values():
        assert data["assignments"][str(a.pk)]["time"] == annotation_time(a, list(Box.objects.filter(assignment=a)))
    fast, slow = (data["assignments"][str(qa_scene["assignments"][n].pk)]["time"]["per_object"]
                  for n in ("carl", "alice"))
    assert fast < slow  # the careless worker was quicker
    cons = next(r for r in rep["table1"] if r["setting"] == "consensus")
    assert cons["mean_iou"] == pytest.approx(expected.consensus_gold["mean_iou"], abs=1e-12)
    assert cons["mean_iou"] > 0.8 and cons["recall"] > 0.9
    ranks = {r["label"]: r["rank"] for r in rep["workers"]}
    assert ranks["carl"] == 3
    assert rep["table3"][0]["scene"] == task.scene.name
    assert rep["table3"][0]["settings"]["full (crowd)"]["mean_iou"] == pytest.approx(pooled["mean_iou"], abs=1e-12)

    # trust follows the gold results and agreement
    trust = {w.external_id: w.annotator.trust for w in Worker.objects.select_related("annotator")}
    assert trust["carl"] < 0.5 < min(trust["alice"], trust["bob"])
    task.refresh_from_db()
    assert task.status == AnnotationTask.Status.COMPLETE


@pytest.mark.django_db
def test_running_qa_twice_changes_nothing(qa_scene):
    task = qa_scene["task"]
    run_task_qa(task.pk)
    snapshot = (QAReport.objects.count(), ConsensusBox.objects.count(),
                sorted(Worker.objects.values_list("external_id", "annotator__trust")),
                sorted(Assignment.objects.values_list("pk", "agreement_iou", "gold_iou", "gold_recall")))
    again = run_task_qa(task.pk)
    assert again["skipped"]
    assert snapshot == (QAReport.objects.count(), ConsensusBox.objects.count(),
                        sorted(Worker.objects.values_list("external_id", "annotator__trust")),
                        sorted(Assignment.objects.values_list("pk", "agreement_iou", "gold_iou", "gold_recall")))
    # approving an assignment does not make the report stale
    Assignment.objects.filter(pk=qa_scene["assignments"]["alice"].pk).update(status=Assignment.Status.APPROVED)
    assert run_task_qa(task.pk)["skipped"]
    # a changed box makes a new report, but trust moves only once per assignment
    box = Box.objects.filter(assignment=qa_scene["assignments"]["bob"]).first()
    Box.objects.filter(pk=box.pk).update(x=box.x + 0.3)
    out = run_task_qa(task.pk)
    assert not out.get("skipped") and QAReport.objects.filter(task=task).count() == 2
    assert sorted(Worker.objects.values_list("external_id", "annotator__trust")) == snapshot[2]
    assert TrustChange.objects.count() == 3  # one per assignment, from the first report
    # the crowd's periodic policy run finds nothing left to move
    from workers.jobs import apply_approval_policy

    assert apply_approval_policy(task_id=task.pk)["trust_moved"] == 0
    assert sorted(Worker.objects.values_list("external_id", "annotator__trust")) == snapshot[2]


@pytest.mark.django_db
def test_trust_weights_the_next_tasks_consensus(qa_scene):
    task = qa_scene["task"]
    Annotator.objects.filter(worker__external_id="carl").update(trust=0.01)
    Annotator.objects.filter(worker__external_id__in=["alice", "bob"]).update(trust=0.9)
    run_task_qa(task.pk)
    data = QAReport.objects.get(task=task).data
    carl = str(qa_scene["assignments"]["carl"].pk)
    change = TrustChange.objects.get(assignment_id=int(carl))
    assert change.before == pytest.approx(0.01) and change.report.task_id == task.pk
    assert data["assignments"][carl]["trust"] == pytest.approx(0.01)
    trust = {w: 0.9 for w in qa_scene["subs"]}
    trust[carl] = 0.01
    expected = aggregate(qa_scene["subs"], reference=qa_scene["reference"], trust=trust, gold_frames=GOLD)
    assert data["consensus_gold"]["mean_iou"] == pytest.approx(expected.consensus_gold["mean_iou"], abs=1e-12)


@pytest.mark.django_db
def test_time_per_object_sources(qa_scene):
    """One rule for the tool, QA and reports: the event timeline, else active_seconds, else timestamps."""
    a = qa_scene["assignments"]["alice"]
    boxes = list(Box.objects.filter(assignment=a))
    n = len(boxes)
    t = annotation_time(a, boxes)
    # each box: created, edited 10 s later, the next one 3 s after that (every gap under the idle limit)
    assert t["source"] == "events" and t["objects"] == n
    assert t["seconds"] == pytest.approx(10.0 * n + 3.0 * (n - 1)) == pytest.approx(active_seconds(a))
    AnnotationEvent.objects.filter(assignment=a).delete()
    Assignment.objects.filter(pk=a.pk).update(active_seconds=120.0)
    a.refresh_from_db()
    t = annotation_time(a, boxes)
    assert t["source"] == "active_seconds" and t["per_object"] == pytest.approx(120.0 / n)
    Assignment.objects.filter(pk=a.pk).update(active_seconds=0.0)
    a.refresh_from_db()
    Box.objects.filter(assignment=a).update(created_at=T0, updated_at=T0 + dt.timedelta(seconds=7))
    t = annotation_time(a, list(Box.objects.filter(assignment=a)))
    assert t["source"] == "box_timestamps" and t["per_object"] == pytest.approx(7.0)


@pytest.mark.django_db
def test_idle_time_is_clipped(qa_scene):
    a = qa_scene["assignments"]["bob"]
    box = Box.objects.filter(assignment=a).first()
    AnnotationEvent.objects.filter(assignment=a).delete()
    for s in (0, 5, 3600 + 5, 3600 + 9):  # an hour's pause in the middle
        AnnotationEvent.objects.create(assignment=a, box=box, kind="box_edit", client_time=T0 + dt.timedelta(seconds=s))
    t = annotation_time(a, [box])
    assert t["seconds"] == pytest.approx(5 + IDLE_AFTER_S + 4)


@pytest.mark.django_db
def test_incomplete_task_is_not_queued(qa_scene, django_capture_on_commit_callbacks):
    from tasks.qa_jobs import assignment_submitted, qa_sweep

    task = qa_scene["task"]
    extra = Assignment.objects.create(task=task, status=Assignment.Status.IN_PROGRESS)
    assert not is_complete(task)
    with django_capture_on_commit_callbacks(execute=True):
        assert not assignment_submitted(qa_scene["assignments"]["alice"])
    assert not QAReport.objects.exists()
    assert qa_sweep(task.scene.project_id) == {"reports": 0, "unchanged": 0}
    Assignment.objects.filter(pk=extra.pk).update(status=Assignment.Status.EXPIRED)
    with django_capture_on_commit_callbacks(execute=True):
        assert assignment_submitted(qa_scene["assignments"]["alice"])  # eager: runs in-process
    assert QAReport.objects.filter(task=task).count() == 1
    assert qa_sweep(task.scene.project_id) == {"reports": 0, "unchanged": 1}


@pytest.mark.django_db
def test_qa_report_command_formats(qa_scene, tmp_path, capsys):
    task = qa_scene["task"]
    call_command("qa_report", "--project", "qa", "--format", "json", "--refresh")
    rep = json.loads(capsys.readouterr().out)
    assert QAReport.objects.filter(task=task).count() == 1
    assert [r["setting"] for r in rep["table1"]] == ["full (crowd)", "consensus"]
    assert rep["workers"][-1]["label"] == "carl"
    out = tmp_path / "report.html"
    call_command("qa_report", "--project", "qa", "--format", "html", "--out", str(out))
    html = out.read_text()
    assert html.count("<svg") == 2 and "Table 1" in html and "Table 3" in html and "carl" in html
    call_command("qa_report", "--project", "qa", "--format", "csv", "--table", "table1")
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert rows[0]["setting"] == "full (crowd)"
    assert float(rows[0]["mean_iou_pct"]) == pytest.approx(100 * rep["table1"][0]["mean_iou"], abs=0.006)
    call_command("qa_report", "--project", "qa", "--format", "csv", "--scene", task.scene.name)
    text = capsys.readouterr().out
    assert "table,table1" in text and "table,table3" in text and "table,workers" in text


@pytest.mark.django_db
def test_accept_consensus_takes_the_majority_boxes(qa_scene):
    run_task_qa(qa_scene["task"].pk)
    report = QAReport.objects.get()
    n = accept_boxes(report)
    majority = [c for c in report.data["clusters"] if c["in_result"]]
    assert n == len(majority) == ConsensusBox.objects.filter(accepted=True).count()
    assert not ConsensusBox.objects.filter(accepted=True, agreement__lte=0.5).exists()


@pytest.mark.celery_worker
@pytest.mark.django_db(transaction=True)
def test_qa_job_on_a_real_worker(qa_scene, media_dir, celery_worker_factory, client_app):
    import tasks.jobs
    from tests.platform.fixtures import worker_database_url

    if not hasattr(tasks.jobs, "run_task_qa_job"):
        pytest.skip("tasks.jobs does not import tasks.qa_jobs yet: the worker would not know tasks.qa_task")
    task = qa_scene["task"]
    celery_worker_factory(env={"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(media_dir)})
    first = client_app.signature("tasks.qa_task", args=(task.pk,)).apply_async().get(timeout=180)
    assert not first.get("skipped") and QAReport.objects.filter(task=task).count() == 1
    again = client_app.signature("tasks.qa_task", args=(task.pk,)).apply_async().get(timeout=180)
    assert again["skipped"] and again["report"] == first["report"]
    expected = direct(qa_scene)
    a = Assignment.objects.get(pk=qa_scene["assignments"]["carl"].pk)
    assert a.gold_iou == pytest.approx(expected.gold[str(a.pk)]["mean_iou"], abs=1e-12)
