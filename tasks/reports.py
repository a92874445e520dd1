"""Paper-style QA reports of a project (or one scene): Table 1, Table 3, workers; HTML, CSV, JSON.

Figures are pooled over the latest QA report of every task, the paper's way: the per-object IoUs
of all workers of a group are put together, then summarised by the shared rule (mean and STD over
IoU > 0, recall at 0.5 over every object, ``sane.metrics.summarize_ious``); time per object
is the group's seconds over its objects. "Gold" figures compare workers with the reference boxes
of gold frames; "agreement" figures compare them with the consensus.

Table 1 rows are tool configurations by worker group (crowd / skilled), plus the consensus;
Table 3 rows are scenes with the mean IoU and time of each setting. The plots are inline SVG
drawn here: an IoU histogram per setting and the per-worker agreement.
"""

from __future__ import annotations

import csv
import io
import json
from html import escape

import numpy as np
from django.utils import timezone

from sane.metrics import summarize_ious
from sane.qa import quality
from tasks.models import AnnotationTask, Project
from tasks.qa import latest_report
from workers.models import Worker

FORMATS = ("html", "csv", "json")
CONSENSUS = "consensus"
PALETTE = ("#4fb3ff", "#ff8a4f", "#7ad36b", "#d36bd0", "#e8d44d", "#6be3d6", "#ff5a7a", "#a0a0ff")


def _pct(v) -> str:
    return "-" if v is None else f"{100.0 * v:.2f}"


def _secs(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def setting_name(tool_config: str, group: str) -> str:
    return f"{tool_config} ({group})"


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
    """IoUs, seconds and objects pooled over assignments."""

    def __init__(self):
        self.gold: list[float] = []
        self.agree: list[float] = []
        self.seconds = 0.0
        self.timed_objects = 0
        self.objects = 0
        self.assignments = 0
        self.people: set = set()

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
            name = setting_name(info.get("tool_config", "?"), info.get("group", "?"))
            settings.setdefault(name, _Pool()).add(data, w, info)
            scenes.setdefault(sname, {}).setdefault(name, _Pool()).add(data, w, info)
            person = info.get("person") or w
            p = people.setdefault(person, {"label": info.get("label", person), "group": info.get("group"),
                                           "pool": _Pool(), "trust": None, "tracks": {}})
            p["pool"].add(data, w, info)
            after = (data.get("trust_update") or {}).get("after", {}).get(w)
            p["trust"] = after if after is not None else info.get("trust")
            for kind in ("agreement_tracks", "gold_tracks"):
                t = (data.get(kind) or {}).get(w)
                if t:
                    acc = p["tracks"].setdefault(kind, {})
                    for k, v in t.items():
                        acc[k] = acc.get(k, 0) + int(v)

    table1 = []
    for name in sorted(settings):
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
        for name, pool in sorted(scenes[sname].items()):
            f = _row_figures(pool.figures())
            row["settings"][name] = {"mean_iou": f["mean_iou"], "std_iou": f["std_iou"], "recall": f["recall"],
                                     "time_per_object": f["time_per_object"], "basis": f["basis"]}
        ious = consensus_scene.get(sname) or []
        if ious:
            s = summarize_ious(ious)
            row["settings"][CONSENSUS] = {"mean_iou": s["mean_iou"], "std_iou": s["std_iou"],
                                          "recall": s["recall_50"], "time_per_object": None, "basis": "gold"}
        table3.append(row)

    current = dict(Worker.objects.filter(pk__in=[int(k.split(":")[1]) for k in people if k.startswith("worker:")])
                   .values_list("pk", "trust_score"))
    for person, p in people.items():
        if person.startswith("worker:") and int(person.split(":")[1]) in current:
            p["trust"] = current[int(person.split(":")[1])]  # the worker's trust now, after every task
    workers = []
    for person, p in people.items():
        f = p["pool"].figures()
        q = quality(f["gold"]) if f["gold"] else quality(f["agreement"])
        workers.append({"person": person, "label": p["label"], "group": p["group"], "assignments": f["assignments"],
                        "objects": f["objects"], "time_per_object": f["time_per_object"],
                        "agreement": f["agreement"], "gold": f["gold"], "trust": p["trust"],
                        "tracks": p["tracks"], "quality": q})
    workers.sort(key=lambda r: (r["quality"] is None, -(r["quality"] or 0.0), r["label"]))
    for rank, r in enumerate(workers, 1):
        r["rank"] = rank

    return {"project": project.name, "scene": None if scene is None else scene.name,
            "generated_at": timezone.now().isoformat(), "tasks": tasks,
            "table1": table1, "table3": table3, "workers": workers}


def _row_figures(f: dict) -> dict:
    """A Table 1 row: gold figures where the group had gold objects, else agreement figures."""
    basis = "gold" if f["gold"] else ("agreement" if f["agreement"] else None)
    s = f[basis] if basis else None
    return {**f, "basis": basis, "mean_iou": s["mean_iou"] if s else None, "std_iou": s["std_iou"] if s else None,
            "recall": s["recall_50"] if s else None}


# --- CSV --------------------------------------------------------------------------------------------

TABLES = ("table1", "table3", "workers", "tasks")


def _table_rows(report: dict, name: str) -> tuple[list[str], list[list]]:
    if name == "table1":
        head = ["setting", "tool_config", "group", "assignments", "workers", "objects", "time_s",
                "mean_iou_pct", "std_iou_pct", "recall_pct", "basis", "agreement_iou_pct", "agreement_recall_pct"]
        rows = []
        for r in report["table1"]:
            a = r.get("agreement") or {}
            rows.append([r["setting"], r["tool_config"], r["group"], r["assignments"], r["workers"], r["objects"],
                         _secs(r["time_per_object"]), _pct(r["mean_iou"]), _pct(r["std_iou"]), _pct(r["recall"]),
                         r["basis"], _pct(a.get("mean_iou")), _pct(a.get("recall_50"))])
        return head, rows
    if name == "table3":
        names = sorted({n for row in report["table3"] for n in row["settings"]})
        head = ["scene"] + [f"{n} mean_iou_pct" for n in names] + [f"{n} time_s" for n in names]
        rows = []
        for row in report["table3"]:
            s = row["settings"]
            rows.append([row["scene"]] + [_pct(s.get(n, {}).get("mean_iou")) for n in names]
                        + [_secs(s.get(n, {}).get("time_per_object")) for n in names])
        return head, rows
    if name == "workers":
        head = ["rank", "worker", "group", "assignments", "objects", "time_s", "agreement_iou_pct",
                "agreement_std_pct", "agreement_recall_pct", "gold_iou_pct", "gold_std_pct", "gold_recall_pct",
                "trust", "id_switches"]
        rows = []
        for r in report["workers"]:
            a, g = r.get("agreement") or {}, r.get("gold") or {}
            rows.append([r["rank"], r["label"], r["group"], r["assignments"], r["objects"], _secs(r["time_per_object"]),
                         _pct(a.get("mean_iou")), _pct(a.get("std_iou")), _pct(a.get("recall_50")),
                         _pct(g.get("mean_iou")), _pct(g.get("std_iou")), _pct(g.get("recall_50")),
                         "-" if r["trust"] is None else f"{r['trust']:.3f}",
                         r["tracks"].get("agreement_tracks", {}).get("id_switches", 0)])
        return head, rows
    if name == "tasks":
        head = ["task", "scene", "frame_start", "frame_end", "status", "workers", "clusters", "result_boxes",
                "accepted", "report"]
        return head, [[t["task"], t["scene"], t["frames"][0], t["frames"][1], t["status"], t["workers"],
                       t["clusters"], t["result_boxes"], t["accepted"], t["report"]] for t in report["tasks"]]
    raise ValueError(f"unknown table {name!r}; choose from {TABLES}")


def to_csv(report: dict, table: str | None = None) -> str:
    """One table as plain CSV, or all of them as sections: a ``table,NAME`` row, the header, the
    rows and an empty row."""
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    for name in ([table] if table else TABLES):
        head, rows = _table_rows(report, name)
        if not table:
            out.writerow(["table", name])
        out.writerow(head)
        out.writerows(rows)
        if not table:
            out.writerow([])
    return buf.getvalue()


def to_json(report: dict) -> str:
    return json.dumps(report, indent=1, allow_nan=False)


# --- SVG plots ---------------------------------------------------------------------------------------


def iou_histogram_svg(series: dict[str, list[float]], bins: int = 20, width: int = 640, height: int = 240) -> str:
    """Grouped histogram of IoUs per setting; IoU = 0 (missed objects) gets its own bar on the left."""
    left, bottom, top, right = 44, 34, 12, 12
    names = [n for n in series if series[n]]
    plot_w, plot_h = width - left - right, height - top - bottom
    edges = np.linspace(0.0, 1.0, bins + 1)
    counts = {}
    for n in names:
        a = np.asarray(series[n], dtype=np.float64)
        pos = a[a > 0]
        h, _ = np.histogram(pos, bins=edges)
        counts[n] = np.concatenate([[int(np.sum(a <= 0))], h]) / max(a.size, 1)  # share of objects
    slots = bins + 1
    peak = max([float(c.max()) for c in counts.values()] + [0.05])
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="plot iou-histogram" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" role="img" aria-label="IoU histogram">',
             f'<rect x="0" y="0" width="{width}" height="{height}" fill="#fff"/>']
    slot_w = plot_w / slots
    bar_w = slot_w * 0.85 / max(len(names), 1)
    for k, n in enumerate(names):
        color = PALETTE[k % len(PALETTE)]
        for s, v in enumerate(counts[n]):
            if v <= 0:
                continue
            h = plot_h * v / peak
            x = left + s * slot_w + 0.075 * slot_w + k * bar_w
            parts.append(f'<rect x="{x:.1f}" y="{top + plot_h - h:.1f}" width="{bar_w:.1f}" height="{h:.1f}" '
                         f'fill="{color}"><title>{escape(n)}: {100 * v:.1f}%</title></rect>')
    # axes
    parts.append(f'<line x1="{left}" y1="{top + plot_h}" x2="{left + plot_w}" y2="{top + plot_h}" stroke="#333"/>')
    parts.append(f'<line x1="{left}" y1="{top}" x2="{left}" y2="{top + plot_h}" stroke="#333"/>')
    ticks = [(left + 0.5 * slot_w, "miss")] + [(left + slot_w * (1 + v * bins), f"{v:g}") for v in (0, 0.5, 1)]
    for x, text in ticks:
        parts.append(f'<text x="{x:.1f}" y="{height - bottom + 14}" font-size="10" text-anchor="middle">{text}</text>')
    parts.append(f'<text x="{left + plot_w / 2:.1f}" y="{height - 4}" font-size="11" text-anchor="middle">'
                 'BEV IoU with the reference (share of objects)</text>')
    for frac in (0.5, 1.0):
        y = top + plot_h - plot_h * frac
        parts.append(f'<text x="{left - 4}" y="{y + 3:.1f}" font-size="10" text-anchor="end">'
                     f'{100 * peak * frac:.0f}%</text>')
    for k, n in enumerate(names):
        colour = PALETTE[k % len(PALETTE)]
        parts.append(f'<rect x="{left + 8}" y="{top + 4 + 14 * k}" width="10" height="10" fill="{colour}"/>'
                     f'<text x="{left + 22}" y="{top + 13 + 14 * k}" font-size="11">{escape(n)}</text>')
    parts.append("</svg>")
    return "".join(parts)


def worker_agreement_svg(workers: list[dict], width: int = 640) -> str:
    """Per worker: mean IoU with the consensus (bar, STD whisker) and recall (dot), in rank order."""
    row_h, left, right, top = 22, 170, 20, 20
    height = top + row_h * max(len(workers), 1) + 30
    plot_w = width - left - right
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="plot worker-agreement" width="{width}" '
             f'height="{height}" viewBox="0 0 {width} {height}" role="img" aria-label="per-worker agreement">',
             f'<rect x="0" y="0" width="{width}" height="{height}" fill="#fff"/>']
    for frac in (0.0, 0.5, 1.0):
        x = left + plot_w * frac
        parts.append(f'<line x1="{x:.1f}" y1="{top - 4}" x2="{x:.1f}" y2="{height - 26}" stroke="#ccc"/>'
                     f'<text x="{x:.1f}" y="{top - 8}" font-size="10" text-anchor="middle">{100 * frac:.0f}%</text>')
    for i, r in enumerate(workers):
        y = top + i * row_h
        a = r.get("agreement") or {}
        mean, std, rec = a.get("mean_iou"), a.get("std_iou"), a.get("recall_50")
        parts.append(f'<text x="{left - 6}" y="{y + 14}" font-size="11" text-anchor="end">'
                     f'{r["rank"]}. {escape(str(r["label"]))}</text>')
        if mean is not None:
            parts.append(f'<rect class="agreement-bar" x="{left}" y="{y + 4}" width="{plot_w * mean:.1f}" height="12" '
                         f'fill="{PALETTE[0]}"><title>mean IoU {100 * mean:.1f}%</title></rect>')
            lo, hi = max(mean - std, 0.0), min(mean + std, 1.0)
            parts.append(f'<line x1="{left + plot_w * lo:.1f}" y1="{y + 10}" x2="{left + plot_w * hi:.1f}" '
                         f'y2="{y + 10}" stroke="#222" stroke-width="1.5"/>')
        if rec is not None:
            parts.append(f'<circle cx="{left + plot_w * rec:.1f}" cy="{y + 10}" r="4" fill="{PALETTE[1]}">'
                         f'<title>recall {100 * rec:.1f}%</title></circle>')
    parts.append(f'<rect x="{left}" y="{height - 20}" width="10" height="10" fill="{PALETTE[0]}"/>'
                 f'<text x="{left + 14}" y="{height - 11}" font-size="11">mean IoU with the consensus (± STD)</text>'
                 f'<circle cx="{left + 260}" cy="{height - 15}" r="4" fill="{PALETTE[1]}"/>'
                 f'<text x="{left + 268}" y="{height - 11}" font-size="11">recall@0.5</text>')
    parts.append("</svg>")
    return "".join(parts)


# --- HTML ---------------------------------------------------------------------------------------------

_CSS = """
body.qa-report { font-family: system-ui, sans-serif; color: #111; background: #fff; margin: 1.5rem; }
.qa-report table { border-collapse: collapse; margin: .5rem 0 1.5rem; }
.qa-report th, .qa-report td { border: 1px solid #bbb; padding: .25rem .5rem; text-align: right; }
.qa-report th:first-child, .qa-report td:first-child { text-align: left; }
.qa-report caption { text-align: left; font-weight: 600; padding: .25rem 0; }
.qa-report .plot { display: block; margin: .5rem 0 1.5rem; border: 1px solid #ddd; }
"""


def _html_table(caption: str, head: list[str], rows: list[list], cls: str) -> str:
    out = [f'<table class="{cls}"><caption>{escape(caption)}</caption><thead><tr>']
    out += [f"<th>{escape(str(h))}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for row in rows:
        out.append("<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in row) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def to_html_fragment(report: dict) -> str:
    """The tables and plots, to be embedded in a page (the reviewer pages use it)."""
    t1 = [[r["setting"], _secs(r["time_per_object"]), _pct(r["mean_iou"]), _pct(r["std_iou"]), _pct(r["recall"]),
           r["basis"] or "-", "-" if r["objects"] is None else r["objects"],
           _pct((r.get("agreement") or {}).get("mean_iou")), _pct((r.get("agreement") or {}).get("recall_50"))]
          for r in report["table1"]]
    names = sorted({n for row in report["table3"] for n in row["settings"]})
    t3 = [[row["scene"]] + [_pct(row["settings"].get(n, {}).get("mean_iou")) for n in names]
          + [_secs(row["settings"].get(n, {}).get("time_per_object")) for n in names if n != CONSENSUS]
          for row in report["table3"]]
    head3 = ["Scene"] + [f"Mean IoU (%) {n}" for n in names] + [f"Time (s) {n}" for n in names if n != CONSENSUS]
    _, wrows = _table_rows(report, "workers")
    whead = ["Rank", "Worker", "Group", "Assignments", "Objects", "Time (s)", "Agreement IoU (%)",
             "Agreement STD (%)", "Agreement recall (%)", "Gold IoU (%)", "Gold STD (%)", "Gold recall (%)",
             "Trust", "ID switches"]
    series = {r["setting"]: r.get("gold_ious") or [] for r in report["table1"]}
    parts = [
        _html_table("Table 1. Accuracy and efficiency by tool configuration and worker group",
                    ["Setting", "Time (s)", "Mean IoU (%)", "STD IoU (%)", "Recall (%)", "Scored against", "Objects",
                     "Agreement IoU (%)", "Agreement recall (%)"], t1, "table1"),
        _html_table("Table 3. Accuracy and efficiency per scene", head3, t3, "table3"),
        "<h2>IoU histogram</h2>",
        iou_histogram_svg(series) if any(series.values()) else "<p>No gold frames scored yet.</p>",
        "<h2>Per-worker agreement</h2>",
        worker_agreement_svg(report["workers"]),
        _html_table("Workers, best first", whead, wrows, "workers"),
    ]
    return "\n".join(parts)


def to_html(report: dict) -> str:
    """A standalone HTML document (no external files)."""
    title = f"QA report: {report['project']}" + (f" / {report['scene']}" if report.get("scene") else "")
    return (f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
            f"<style>{_CSS}</style></head><body class=\"qa-report\"><h1>{escape(title)}</h1>"
            f"<p>Generated {escape(report['generated_at'])}; {len(report['tasks'])} task(s) with a QA report. "
            "Mean and STD IoU over objects with IoU &gt; 0; recall at IoU &ge; 0.5 over every object.</p>"
            f"{to_html_fragment(report)}</body></html>\n")


def render(report: dict, fmt: str, table: str | None = None) -> str:
    if fmt == "json":
        return to_json(report)
    if fmt == "csv":
        return to_csv(report, table)
    if fmt == "html":
        return to_html(report)
    raise ValueError(f"format must be one of {FORMATS}")
