"""QA reports on a fixed set of QA reports (no engine run): CSV and JSON pinned, the HTML page and the
download one rendering, labels escaped, the SVG plots well-formed with a mark per worker and per bin.

The fixture writes QAReport rows by hand, with fixed primary keys and times, so every figure of
the report is known in advance (``tests/platform/test_reports_golden.py`` holds the expected outputs).
"""

from __future__ import annotations

import datetime as dt
import json
import re
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from django.contrib import admin
from django.core.management import call_command
from django.urls import include, path, reverse

import tasks.admin_qa  # noqa: F401 - registers the QA admin before the admin urls are built
from sane_platform import views
from tasks import reports
from tasks.models import AnnotationTask, Project, QAReport, Scene
from tasks.report_plots import iou_histogram, iou_histogram_svg, worker_agreement, worker_agreement_svg
from tests.conftest import ROOT
from tests.platform.test_reports_golden import GOLDEN_CSV, GOLDEN_JSON

urlpatterns = [
    path("", views.home, name="home"),  # the base template links it
    path("admin/", admin.site.urls),
    path("review/", include("tasks.review_urls")),
]

pytestmark = [pytest.mark.django_db, pytest.mark.urls(__name__)]

NOW = dt.datetime(2026, 3, 2, 12, 0, tzinfo=dt.UTC)
EVIL = "<script>alert(1)</script> & 'eve\""
SVG = "{http://www.w3.org/2000/svg}"


def _assignment(tool, group, person, label, trust, seconds, objects):
    return {"tool_config": tool, "group": group, "person": person, "label": label, "trust": trust,
            "time": {"seconds": seconds, "objects": objects}}


SCENE_A = {
    "workers": ["11", "12", "13"],
    "assignments": {"11": _assignment("all", "crowd", "user:1", "alice", 0.5, 40.0, 4),
                    "12": _assignment("all", "crowd", "user:2", EVIL, 0.5, 12.5, 5),
                    "13": _assignment("box", "skilled", "user:3", "sam", 0.8, None, 3)},
    "gold": {"11": {"ious": [0.0, 0.55, 0.62, 0.91]}, "12": {"ious": [0.3, 0.0, 0.75]}},
    "agreement": {"11": {"ious": [0.8, 0.7, 0.9, 0.65]}, "12": {"ious": [0.4, 0.0, 0.5, 0.6, 0.45]},
                  "13": {"ious": [0.85, 0.9, 0.95]}},
    "consensus_gold": {"ious": [0.7, 0.8, 0.0]},
    "clusters": [{"in_result": True}, {"in_result": True}, {"in_result": False}],
    "trust_update": {"after": {"11": 0.62, "12": 0.41}},
    "agreement_tracks": {"11": {"id_switches": 0, "fragments": 1}, "12": {"id_switches": 2, "fragments": 3}},
    "gold_tracks": {"11": {"id_switches": 1}},
}
SCENE_B = {
    "workers": ["21", "22"],
    "assignments": {"21": _assignment("all", "crowd", "user:1", "alice", 0.62, 20.0, 2),
                    "22": _assignment("box", "skilled", "user:4", "dora", 0.5, 9.0, 0)},
    "gold": {"21": {"ious": [0.88, 0.77]}},
    "agreement": {"21": {"ious": [0.9, 0.8]}},
    "clusters": [{"in_result": True}],
}


@pytest.fixture
def fixed(db, monkeypatch):
    """Two scenes, two tasks, their latest QA reports (and an older one that must be ignored)."""
    monkeypatch.setattr(reports, "timezone", types.SimpleNamespace(now=lambda: NOW))
    project = Project.objects.create(pk=501, name="fixed <b>project</b>")
    tasks = []
    for pk, name, frames in ((601, "scene-a", (0, 9)), (602, "scene-b", (0, 4))):
        scene = Scene.objects.create(pk=pk, project=project, name=name, source="test", layout="kitti",
                                     source_key=name, frame_count=frames[1] + 1)
        tasks.append(AnnotationTask.objects.create(pk=pk + 100, scene=scene, frame_start=frames[0],
                                                   frame_end=frames[1], status=AnnotationTask.Status.COMPLETE))
    rows = [(801, tasks[0], "old", {"workers": ["99"], "assignments": {"99": _assignment(
                "stale", "crowd", "user:9", "ghost", 0.1, 1.0, 1)}}, NOW - dt.timedelta(days=2)),
            (802, tasks[0], "a-v2", SCENE_A, NOW - dt.timedelta(hours=1)),
            (803, tasks[1], "b-v1", SCENE_B, NOW - dt.timedelta(minutes=30))]
    for pk, task, key, data, at in rows:
        QAReport.objects.create(pk=pk, task=task, key=key, data=data)
        QAReport.objects.filter(pk=pk).update(created_at=at)
    return project


def _svgs(html: str) -> list[ET.Element]:
    return [ET.fromstring(m) for m in re.findall(r"<svg\b.*?</svg>", html, flags=re.S)]


def _body(html: str) -> str:
    found = re.findall(r'<section class="qa-report-body">.*?</section>', html, flags=re.S)
    assert len(found) == 1
    return found[0]


def test_csv_and_json_unchanged_on_a_fixed_report(fixed):
    report = reports.build_report(fixed)
    assert reports.render(report, "csv") == GOLDEN_CSV
    # the same JSON; key order inside the stored QA data is the database's (PostgreSQL's jsonb sorts keys)
    assert json.loads(reports.render(report, "json")) == json.loads(GOLDEN_JSON)
    for table in reports.TABLES:  # one table alone is its section of the full CSV, without the marker row
        section = GOLDEN_CSV.split(f"table,{table}\n", 1)[1].split("\n\n", 1)[0] + "\n"
        assert reports.render(report, "csv", table) == section


def test_page_download_and_command_are_one_rendering(admin_client, fixed, tmp_path):
    url = reverse("review:project_report", args=[fixed.pk])
    page = admin_client.get(url).content.decode()
    res = admin_client.get(url, {"format": "html", "download": "1"})
    assert res["Content-Type"].startswith("text/html") and "attachment" in res["Content-Disposition"]
    download = res.content.decode()
    out = tmp_path / "report.html"
    call_command("qa_report", "--project", fixed.name, "--format", "html", "--out", str(out))
    assert out.read_text() == download
    report = reports.build_report(fixed)
    assert _body(page) == _body(download) == reports.to_html_fragment(report).strip()
    assert download == reports.to_html(report)
    for html in (page, download):
        assert "Table 1. Accuracy" in html and "Table 3. Accuracy" in html and html.count("<svg") == 2
        assert "fixed &lt;b&gt;project&lt;/b&gt;" in html and "<b>project" not in html
    assert "<title>QA report: fixed &lt;b&gt;project&lt;/b&gt;</title>" in download


def test_worker_label_is_escaped_in_the_page_and_the_svg(admin_client, fixed):
    page = admin_client.get(reverse("review:project_report", args=[fixed.pk])).content.decode()
    assert "<script>alert" not in page
    escaped = "&lt;script&gt;alert(1)&lt;/script&gt; &amp; &#x27;eve&quot;"
    assert f"<td>{escaped}</td>" in page  # the workers table
    _, agreement = _svgs(page)
    labels = [t.text for t in agreement.iter(f"{SVG}text") if t.get("text-anchor") == "end"]
    assert f"3. {EVIL}" in labels  # the parser gives back the label as it was: escaped once, not twice
    assert page.count(escaped) == 2  # the table and the plot, nowhere raw


def test_svg_plots_are_well_formed_with_a_mark_per_worker_and_bin(fixed):
    report = reports.build_report(fixed)
    html = reports.to_html(report)
    histogram, agreement = _svgs(html)
    assert histogram.get("class") == "plot iou-histogram" and agreement.get("class") == "plot worker-agreement"
    # per-worker agreement: a row per worker in rank order, a bar (and STD whisker) per worker with figures
    groups = agreement.findall(f"{SVG}g")
    assert len(groups) == len(report["workers"]) == 4
    with_figures = [w for w in report["workers"] if w["agreement"]]
    bars = agreement.findall(f".//{SVG}rect[@class='agreement-bar']")
    assert len(bars) == len(with_figures) == 3
    assert len(agreement.findall(f".//{SVG}line[@class='std-whisker']")) == 3
    assert len(agreement.findall(f".//{SVG}circle[@class='recall-dot']")) == 3
    for w, bar in zip(with_figures, bars):
        assert float(bar.get("width")) == pytest.approx(450 * w["agreement"]["mean_iou"], abs=0.06)
        assert bar.find(f"{SVG}title").text == f"mean IoU {100 * w['agreement']['mean_iou']:.1f}%"
    # histogram: 20 IoU bins and the miss bin; a bar per setting and non-empty bin, its share in the title
    assert histogram.get("data-bins") == "21"
    series = {r["setting"]: r["gold_ious"] for r in report["table1"] if r["gold_ious"]}
    expected = set()
    for name, ious in series.items():
        a = np.asarray(ious)
        counts = np.concatenate([[np.sum(a <= 0)], np.histogram(a[a > 0], bins=20, range=(0, 1))[0]])
        expected |= {(name, int(b)) for b in np.flatnonzero(counts)}
    rects = histogram.findall(f"{SVG}rect[@class='histogram-bar']")
    got = {(r.find(f"{SVG}title").text.rsplit(": ", 1)[0], int(r.get("data-bin"))) for r in rects}
    assert got == expected and len(rects) == len(expected)
    for name in series:
        shares = [float(r.find(f"{SVG}title").text.rsplit(": ", 1)[1].rstrip("%")) for r in rects
                  if r.find(f"{SVG}title").text.startswith(name + ":")]
        assert sum(shares) == pytest.approx(100.0, abs=0.3)
    assert max(float(r.get("height")) for r in rects) == pytest.approx(240 - 12 - 34, abs=0.06)  # the peak
    legend = [t.text for t in histogram.iter(f"{SVG}text") if t.get("font-size") == "11"][1:]
    assert legend == list(series)


def test_standalone_svgs_parse_and_follow_the_layout():
    svg = ET.fromstring(iou_histogram_svg({"a": [0.0, 0.5, 0.95], "b": [0.25]}, bins=10))
    assert svg.get("data-bins") == "11" and len(svg.findall(f"{SVG}rect[@class='histogram-bar']")) == 4
    plot = iou_histogram({"a": [0.0, 0.5, 0.95], "empty": []}, bins=10)
    assert [item["setting"] for item in plot["legend"]] == ["a"]  # a setting without IoUs is not drawn
    assert all(isinstance(v, str) for bar in plot["bars"] for k, v in bar.items() if k in ("x", "y", "width"))
    rows = [{"rank": 1, "label": EVIL, "agreement": {"mean_iou": 0.9, "std_iou": 0.3, "recall_50": 1.0}},
            {"rank": 2, "label": "b", "agreement": None}]
    layout = worker_agreement(rows)
    whisker = layout["rows"][0]["whisker"]
    assert float(whisker["x2"]) == pytest.approx(170 + 450)  # mean + STD is clipped at 100 %
    assert float(whisker["x1"]) == pytest.approx(170 + 450 * 0.6, abs=0.06)
    svg = ET.fromstring(worker_agreement_svg(rows))
    assert len(svg.findall(f"{SVG}g")) == 2 and len(svg.findall(f".//{SVG}rect[@class='agreement-bar']")) == 1
    assert f"1. {EVIL}" in [t.text for t in svg.iter(f"{SVG}text")]


def test_a_report_without_gold_says_so(fixed):
    QAReport.objects.filter(pk__in=[802, 803]).update(data={"workers": ["31"], "assignments": {
        "31": _assignment("all", "crowd", "user:1", "alice", 0.5, 3.0, 1)}, "agreement": {"31": {"ious": [0.5]}}})
    html = reports.to_html(reports.build_report(fixed))
    assert "No gold frames scored yet." in html and html.count("<svg") == 1
    (agreement,) = _svgs(html)
    assert len(agreement.findall(f".//{SVG}rect[@class='agreement-bar']")) == 1


def test_current_trust_is_the_one_lookup_of_a_persons_trust(fixed, monkeypatch):
    monkeypatch.setattr(reports, "_current_trust", lambda people: {"user:2": 0.9} if "user:2" in people else {})
    report = reports.build_report(fixed)
    trust = {w["person"]: w["trust"] for w in report["workers"]}
    assert trust == {"user:1": 0.62, "user:2": 0.9, "user:3": 0.8, "user:4": 0.5}
    assert ",0.900," in reports.to_csv(report, "workers")


def test_report_templates_build_no_markup_outside_the_template_engine():
    folder = Path(ROOT / "templates" / "review")
    files = [folder / "report.html", folder / "report_document.html", *folder.glob("_report*.html"),
             *(folder / "plots").glob("*.svg")]
    assert len(files) >= 6
    for f in files:
        text = f.read_text()
        assert "|safe" not in text and "autoescape off" not in text and "safeseq" not in text, f
