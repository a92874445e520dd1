"""Paper-style QA reports of a project (or one scene): Table 1, Table 3, workers; HTML, CSV, JSON.

Figures are pooled over the latest QA report of every task, the paper's way: the per-object IoUs
of all workers of a group are put together, then summarised by the shared rule (mean and STD over
IoU > 0, recall at 0.5 over every object, ``sane.metrics.summarize_ious``); time per object
is the group's seconds over its objects. "Gold" figures compare workers with the reference boxes
of gold frames; "agreement" figures compare them with the consensus.

Table 1 rows are tool configurations by worker group (crowd / skilled), plus the consensus;
Table 2 (``tasks.report_table2``) gives the same settings with actions per object, 95 % bootstrap
intervals and the speed-up over the baseline; Table 3 rows are scenes with the mean IoU and time of
each setting. A setting is "configuration (group)", the configuration read by
``tasks.configurations.configuration_name`` (so an older ``all`` is ``full``), in the paper's order
(baseline, oneclick, motion, guided, full, then any other value). Simulated annotators
(``Annotator.simulated``) are marked in the workers table and counted in Table 2.

This module computes the report as plain data (``build_report``); ``tasks.report_tables`` writes
it as CSV and JSON, ``tasks.report_html`` renders it through Django templates (the page, the
download and the SVG plots: an IoU histogram per setting and the per-worker agreement).
"""

from __future__ import annotations

from django.utils import timezone

from sane.metrics import summarize_ious
from sane.qa import quality
from tasks.configurations import configuration_name
from tasks.models import AnnotationTask, Annotator, Project
from tasks.qa import latest_report
from tasks.report_html import to_html, to_html_fragment
from tasks.report_plots import PALETTE, iou_histogram_svg, worker_agreement_svg
from tasks.report_table2 import build_table2
from tasks.report_tables import CONSENSUS, TABLES, setting_name, setting_order, table_rows, to_csv, to_json

__all__ = ["CONSENSUS", "FORMATS", "PALETTE", "TABLES", "build_report", "iou_histogram_svg", "render",
           "setting_name", "table_rows", "to_csv", "to_html", "to_html_fragment", "to_json", "worker_agreement_svg"]

FORMATS = ("html", "csv", "json")


def _entries(project: Project, scene=None):
    """(task, report) of every task of the project (or scene) that has a QA report."""
    tasks = AnnotationTask.objects.filter(scene__project=project).select_related("scene").order_by(
        "scene__name", "frame_start")
    if scene is not None:
        tasks = tasks.filter(scene=scene)
    for task in tasks:
        report = latest_report(task)
        if report is not None:
            yield task, report


class _Pool:
    """IoUs, seconds, actions and objects pooled over assignments (and kept per assignment, for the
    bootstrap of Table 2)."""

    def __init__(self):
        self.gold: list[float] = []
        self.agree: list[float] = []
        self.seconds = 0.0
        self.timed_objects = 0
        self.objects = 0
        self.assignments = 0
        self.people: set = set()
        self.time_pairs: list[tuple[float, int]] = []  # (seconds, objects) of each timed assignment
        self.action_pairs: list[tuple[int, int]] = []  # (actions, objects) of each assignment with actions

    def add(self, data: dict, w: str, info: dict) -> None:
        gold = (data.get("gold") or {}).get(w)
        if gold:
            self.gold.extend(gold.get("ious", []))
        self.agree.extend((data.get("agreement") or {}).get(w, {}).get("ious", []))
        t = info.get("time") or {}
        self.objects += int(t.get("objects") or 0)
        if t.get("seconds") is not None and t.get("objects"):
            self.seconds += float(t["seconds"])
            self.timed_objects += int(t["objects"])
            self.time_pairs.append((float(t["seconds"]), int(t["objects"])))
        a = info.get("actions") or {}
        if a.get("actions"):  # reports stored before issue 14 have none; see tasks.report_table2
            self.action_pairs.append((int(a["actions"]), int(a.get("objects") or 0)))
        self.assignments += 1
        self.people.add(info.get("person"))

    def figures(self) -> dict:
        gold = summarize_ious(self.gold)
        agree = summarize_ious(self.agree)
        return {
            "assignments": self.assignments,
            "workers": len(self.people),
            "objects": self.objects,
            "time_per_object": (self.seconds / self.timed_objects) if self.timed_objects else None,
            "gold": gold if gold["objects"] else None,
            "agreement": agree if agree["objects"] else None,
            "gold_ious": [float(v) for v in self.gold],
        }

    def actions_per_object(self) -> float | None:
        objects = sum(o for _, o in self.action_pairs)
        return sum(a for a, _ in self.action_pairs) / objects if objects else None


def build_report(project: Project, scene=None) -> dict:
    """The report as plain data (what ``--format json`` prints)."""
    settings: dict[str, _Pool] = {}
    scenes: dict[str, dict[str, _Pool]] = {}
    consensus_all: list[float] = []
    consensus_scene: dict[str, list[float]] = {}
    people: dict[str, dict] = {}
    tasks = []
    for task, report in _entries(project, scene):
        data = report.data or {}
        sname = task.scene.name
        cg = data.get("consensus_gold") or {}
        consensus_all.extend(cg.get("ious", []))
        consensus_scene.setdefault(sname, []).extend(cg.get("ious", []))
        clusters = data.get("clusters", [])
        tasks.append({"task": task.pk, "scene": sname, "frames": [task.frame_start, task.frame_end],
                      "status": task.status, "report": report.pk, "key": report.key,
                      "created_at": report.created_at.isoformat(),
                      "workers": len(data.get("workers", [])),
                      "clusters": len(clusters), "result_boxes": sum(bool(c.get("in_result")) for c in clusters),
                      "accepted": report.boxes.filter(accepted=True).count()})
        for w, info in (data.get("assignments") or {}).items():
            name = setting_name(configuration_name(info.get("tool_config", "?")), info.get("group", "?"))
            settings.setdefault(name, _Pool()).add(data, w, info)
            scenes.setdefault(sname, {}).setdefault(name, _Pool()).add(data, w, info)
            person = info.get("person") or w
            p = people.setdefault(person, {"label": info.get("label", person), "group": info.get("group"),
                                           "pool": _Pool(), "trust": None, "tracks": {}})
            p["pool"].add(data, w, info)
            after = (data.get("trust_update") or {}).get("after", {}).get(w)  # reports stored before issue 13
            p["trust"] = after if after is not None else info.get("trust")
            for kind in ("agreement_tracks", "gold_tracks"):
                t = (data.get(kind) or {}).get(w)
                if t:
                    acc = p["tracks"].setdefault(kind, {})
                    for k, v in t.items():
                        acc[k] = acc.get(k, 0) + int(v)

    table1 = []
    for name in sorted(settings, key=setting_order):
        pool = settings[name]
        tool_config, group = name.rsplit(" (", 1)
        table1.append({"setting": name, "tool_config": tool_config, "group": group.rstrip(")"),
                       **_row_figures(pool.figures())})
    if consensus_all:
        s = summarize_ious(consensus_all)
        table1.append({"setting": CONSENSUS, "tool_config": CONSENSUS, "group": CONSENSUS, "assignments": None,
                       "workers": None, "objects": s["objects"], "time_per_object": None, "gold": s,
                       "agreement": None, "mean_iou": s["mean_iou"], "std_iou": s["std_iou"],
                       "recall": s["recall_50"], "basis": "gold", "gold_ious": [float(v) for v in consensus_all]})

    table3 = []
    for sname in sorted(scenes):
        row = {"scene": sname, "settings": {}}
        for name, pool in sorted(scenes[sname].items(), key=lambda item: setting_order(item[0])):
            f = _row_figures(pool.figures())
            row["settings"][name] = {"mean_iou": f["mean_iou"], "std_iou": f["std_iou"], "recall": f["recall"],
                                     "time_per_object": f["time_per_object"], "basis": f["basis"]}
        ious = consensus_scene.get(sname) or []
        if ious:
            s = summarize_ious(ious)
            row["settings"][CONSENSUS] = {"mean_iou": s["mean_iou"], "std_iou": s["std_iou"],
                                          "recall": s["recall_50"], "time_per_object": None, "basis": "gold"}
        table3.append(row)

    for person, trust in _current_trust(people).items():
        people[person]["trust"] = trust  # the person's trust now, after every task
    simulated = _simulated(people)
    table2, bootstrap = build_table2(settings, lambda pool: _row_figures(pool.figures()), setting_order, simulated)
    workers = []
    for person, p in people.items():
        f = p["pool"].figures()
        q = quality(f["gold"]) if f["gold"] else quality(f["agreement"])
        workers.append({"person": person, "label": p["label"], "group": p["group"], "assignments": f["assignments"],
                        "objects": f["objects"], "time_per_object": f["time_per_object"],
                        "agreement": f["agreement"], "gold": f["gold"], "trust": p["trust"],
                        "tracks": p["tracks"], "quality": q,
                        "actions_per_object": p["pool"].actions_per_object(), "simulated": person in simulated})
    workers.sort(key=lambda r: (r["quality"] is None, -(r["quality"] or 0.0), r["label"]))
    for rank, r in enumerate(workers, 1):
        r["rank"] = rank

    return {"project": project.name, "scene": None if scene is None else scene.name,
            "generated_at": timezone.now().isoformat(), "tasks": tasks,
            "table1": table1, "table3": table3, "workers": workers, "table2": table2,
            "table2_bootstrap": bootstrap}


def _current_trust(people: dict) -> dict:
    """Person key -> trust now, for the annotators of the report (staff keep the trust their latest
    QA report recorded). The one place the report reads who a person is."""
    ids = {int(k.split(":")[1]): k for k in people if k.startswith("annotator:")}
    if not ids:
        return {}
    return {ids[pk]: trust for pk, trust in Annotator.objects.filter(pk__in=list(ids)).values_list("pk", "trust")}


def _simulated(people: dict) -> set:
    """Person keys of the report's simulated annotators (staff users are people)."""
    ids = {int(k.split(":")[1]): k for k in people if k.startswith("annotator:")}
    if not ids:
        return set()
    return {ids[pk] for pk in Annotator.objects.filter(pk__in=list(ids), simulated=True).values_list("pk", flat=True)}


def _row_figures(f: dict) -> dict:
    """A Table 1 row: gold figures where the group had gold objects, else agreement figures."""
    basis = "gold" if f["gold"] else ("agreement" if f["agreement"] else None)
    s = f[basis] if basis else None
    return {**f, "basis": basis, "mean_iou": s["mean_iou"] if s else None, "std_iou": s["std_iou"] if s else None,
            "recall": s["recall_50"] if s else None}


def render(report: dict, fmt: str, table: str | None = None) -> str:
    """The report in one of ``FORMATS``; ``table`` picks one CSV table."""
    if fmt == "json":
        return to_json(report)
    if fmt == "csv":
        return to_csv(report, table)
    if fmt == "html":
        return to_html(report)
    raise ValueError(f"format must be one of {FORMATS}")
