"""Table 2 of the QA report on hand-made QA reports with known figures: one row per configuration and
worker group, bootstrap intervals around each figure, the speed-up over baseline, simulated annotators
marked; in the JSON, the CSV, the HTML download and the reviewer's page alike."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from django.urls import reverse

from sane.metrics import summarize_ious
from tasks import reports
from tasks.actions.annotators import set_simulated
from tasks.models import AnnotationTask, Annotator, Project, QAReport, Scene
from tasks.report_table2 import iou_resamples, ratio_resamples

pytestmark = [pytest.mark.django_db, pytest.mark.urls("tests.platform.test_reports")]

GOLD = {
    "1": [0.8, 0.7, 0.6, 0.0, 0.9, 0.5], "2": [0.85, 0.9, 0.75, 0.8, 0.0], "3": [0.9, 0.9, 0.8, 0.85],
    "4": [0.95, 0.9, 0.92], "5": [0.6, 0.65, 0.0, 0.7, 0.55, 0.4], "6": [0.88, 0.82, 0.9, 0.86, 0.8, 0.9],
}


LABELS: dict[str, str] = {}


def _info(tool, group, person, seconds, objects, actions):
    return {"tool_config": tool, "group": group, "person": person, "label": LABELS.get(person, person), "trust": 0.5,
            "time": {"seconds": seconds, "objects": objects},
            "actions": None if actions is None else {"actions": actions, "objects": objects}}


@pytest.fixture
def table2_project(db):
    project = Project.objects.create(name="t2")
    ann = [Annotator.objects.create(label=n) for n in ("sim-1", "carla")]
    a1, a2 = (f"annotator:{a.pk}" for a in ann)
    LABELS.update({a1: "sim-1", a2: "carla"})
    rows = {
        "one": {"1": _info("baseline", "crowd", a1, 60.0, 6, 30), "2": _info("all", "crowd", a2, 20.0, 5, 10),
                "3": _info("manual", "skilled", "user:1", 40.0, 4, 20),
                "4": _info("full", "skilled", "user:1", 9.0, 3, 6)},
        "two": {"5": _info("baseline", "crowd", a2, 90.0, 6, 42), "6": _info("full", "crowd", a1, 30.0, 6, 12)},
    }
    for i, (name, assignments) in enumerate(rows.items()):
        scene = Scene.objects.create(project=project, name=name, source="t", layout="json", source_key=name)
        task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=9)
        QAReport.objects.create(task=task, key=f"k{i}", data={
            "workers": list(assignments), "assignments": assignments,
            "gold": {w: {"ious": GOLD[w]} for w in assignments},
            "agreement": {w: {"ious": GOLD[w]} for w in assignments}})
    set_simulated([ann[0].pk])
    return project


def _rows(report) -> dict:
    return {r["setting"]: r for r in report["table2"]}


def test_rows_hold_the_known_figures_and_speedups(table2_project):
    report = reports.build_report(table2_project)
    rows = _rows(report)
    assert list(rows) == ["baseline (crowd)", "baseline (skilled)", "full (crowd)", "full (skilled)"]
    base, full = rows["baseline (crowd)"], rows["full (crowd)"]
    assert base["time_per_object"] == pytest.approx(150 / 12) and full["time_per_object"] == pytest.approx(50 / 11)
    assert base["actions_per_object"] == pytest.approx(72 / 12) and full["actions_per_object"] == pytest.approx(2.0)
    pooled = summarize_ious(GOLD["1"] + GOLD["5"])
    assert base["mean_iou"] == pytest.approx(pooled["mean_iou"])
    assert base["recall"] == pytest.approx(pooled["recall_50"])
    assert base["std_iou"] == pytest.approx(pooled["std_iou"]) and base["basis"] == "gold"
    assert full["speedup_time"] == pytest.approx((150 / 12) / (50 / 11))
    assert full["speedup_actions"] == pytest.approx(3.0)
    assert base["speedup_time"] == pytest.approx(1.0) and base["speedup_actions"] == pytest.approx(1.0)
    skilled = rows["full (skilled)"]
    assert skilled["speedup_time"] == pytest.approx(10.0 / 3.0) and skilled["speedup_actions"] == pytest.approx(2.5)
    assert base["workers"] == 2 and base["simulated_workers"] == 1 and rows["full (skilled)"]["simulated_workers"] == 0
    for row in rows.values():  # every interval holds its figure
        for key in ("time_per_object", "mean_iou", "std_iou", "recall", "actions_per_object", "speedup_time",
                    "speedup_actions"):
            lo, hi = row[f"{key}_ci"]
            assert lo <= row[key] + 1e-12 and row[key] <= hi + 1e-12, (row["setting"], key)
    assert report["table2_bootstrap"]["resamples"] == 2000
    assert reports.build_report(table2_project)["table2"] == report["table2"]  # seeded: the same intervals


def test_legacy_values_show_as_their_configuration_in_tables_1_and_3(table2_project):
    report = reports.build_report(table2_project)
    assert [r["setting"] for r in report["table1"]] == list(_rows(report))  # "all" is full, "manual" baseline
    assert set(report["table3"][0]["settings"]) == {"baseline (crowd)", "full (crowd)", "baseline (skilled)",
                                                    "full (skilled)"}


def test_missing_actions_are_left_out_not_counted_as_zero(table2_project):
    report = QAReport.objects.get(key="k1")
    report.data["assignments"]["5"]["actions"] = None  # a report stored before the tool recorded actions
    report.save()
    base = _rows(reports.build_report(table2_project))["baseline (crowd)"]
    assert base["actions_per_object"] == pytest.approx(30 / 6) and base["time_per_object"] == pytest.approx(150 / 12)


def test_csv_json_and_html_carry_table2(admin_client, table2_project):
    report = reports.build_report(table2_project)
    text = reports.render(report, "csv", "table2")
    parsed = list(csv.DictReader(io.StringIO(text)))
    full = next(r for r in parsed if r["setting"] == "full (crowd)")
    assert full["time_s"] == "4.55" and full["actions_per_object"] == "2.00" and full["speedup_actions"] == "3.00"
    assert float(full["time_lo_s"]) <= 4.55 <= float(full["time_hi_s"])
    assert "table,table2" in reports.render(report, "csv")
    assert json.loads(reports.render(report, "json"))["table2"][0]["setting"] == "baseline (crowd)"
    workers = list(csv.DictReader(io.StringIO(reports.render(report, "csv", "workers"))))
    assert {w["worker"]: w["simulated"] for w in workers} == {"sim-1": "yes", "carla": "no", "user:1": "no"}
    html = reports.to_html(report)
    assert "Table 2. Tool configurations by worker group" in html and "2.00 [" in html
    page = admin_client.get(reverse("review:project_report", args=[table2_project.pk])).content.decode()
    assert "Table 2. Tool configurations by worker group" in page and "bootstrap resamples" in page


def test_bootstrap_resamples_follow_the_shared_rule():
    ious = [0.0, 0.3, 0.55, 0.7, 0.9, 0.0, 0.62]
    draws = iou_resamples(ious, np.random.default_rng(7), resamples=50)
    idx = np.random.default_rng(7).integers(0, len(ious), size=(50, len(ious)))
    for k in range(50):
        s = summarize_ious(np.asarray(ious)[idx[k]])
        assert draws["mean_iou"][k] == pytest.approx(s["mean_iou"])
        assert draws["std_iou"][k] == pytest.approx(s["std_iou"])
        assert draws["recall"][k] == pytest.approx(s["recall_50"])
    pairs = [(10.0, 2), (30.0, 3)]
    r = ratio_resamples(pairs, np.random.default_rng(1), resamples=20)
    assert set(np.round(r, 9)) <= {5.0, 10.0, round(40 / 5, 9)}
