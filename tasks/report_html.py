"""The QA report as HTML: one context, one set of Django templates, for the reviewer page and the download.

``report_context`` turns a report (``tasks.reports.build_report``) into what the templates print:
the tables' cells as text and the plots laid out (``tasks.report_plots``). ``templates/review/
_report_body.html`` draws the tables and includes the SVG plot templates; the reviewer page
(``review/report.html``) shows it as ``to_html_fragment`` renders it, and the standalone download
(``review/report_document.html``, what ``qa_report --format html`` and ``?format=html`` return)
includes the same partial with the same context. Autoescaping is on everywhere: no markup is built
in Python.
"""

from __future__ import annotations

from django.template.loader import render_to_string

from tasks.report_plots import iou_histogram, worker_agreement
from tasks.report_tables import CONSENSUS, TABLE2_MEASURES, pct, secs, setting_names, table_rows

BODY_TEMPLATE = "review/_report_body.html"
DOCUMENT_TEMPLATE = "review/report_document.html"

# "Scored objects" is what the IoU and recall are over (gold objects, or consensus objects where the group
# had no gold); "Boxes drawn" counts the group's boxes on every frame (the CSV's ``objects``).
TABLE1_HEAD = ["Setting", "Time (s)", "Mean IoU (%)", "STD IoU (%)", "Recall (%)", "Scored against",
               "Scored objects", "Boxes drawn", "Agreement IoU (%)", "Agreement recall (%)"]
WORKERS_HEAD = ["Rank", "Worker", "Group", "Assignments", "Objects", "Time (s)", "Agreement IoU (%)",
                "Agreement STD (%)", "Agreement recall (%)", "Gold IoU (%)", "Gold STD (%)", "Gold recall (%)",
                "Trust", "ID switches", "Actions / object", "Simulated"]
TABLE2_HEAD = ["Setting", "Time (s)", "Mean IoU (%)", "STD IoU (%)", "Recall (%)", "Actions / object",
               "Speed-up, time (x)", "Speed-up, actions (x)", "Scored against", "Workers (simulated)", "Objects"]
TABLE2_CAPTION = ("Table 2. Tool configurations by worker group: each figure with its 95 % bootstrap interval "
                  "[low, high]; speed-up over the same group's baseline")


def _cells(row: list) -> list[str]:
    return [str(v) for v in row]


def _with_interval(r: dict, key: str, cell) -> str:
    ci = r.get(f"{key}_ci")
    value = cell(r.get(key))
    return value if ci is None else f"{value} [{cell(ci[0])}, {cell(ci[1])}]"


def _scored_objects(r: dict) -> str:
    """How many objects a Table 1 row's IoU and recall are over (those of its basis)."""
    basis = r.get("basis")
    n = (r.get(basis) or {}).get("objects") if basis else None
    return "-" if n is None else str(n)


def table2_rows(report: dict) -> list[list[str]]:
    cells = {key: cell for key, _, _, cell in TABLE2_MEASURES}
    return [[r["setting"]] + [_with_interval(r, key, cells[key]) for key, *_ in TABLE2_MEASURES]
            + [r["basis"] or "-", f"{r['workers']} ({r['simulated_workers']})", str(r["objects"])]
            for r in report.get("table2", [])]


def report_title(report: dict) -> str:
    return f"QA report: {report['project']}" + (f" / {report['scene']}" if report.get("scene") else "")


def report_context(report: dict) -> dict:
    """What the report templates print: a table is ``{"caption", "cls", "head", "rows"}`` of text."""
    table1 = [_cells([r["setting"], secs(r["time_per_object"]), pct(r["mean_iou"]), pct(r["std_iou"]),
                      pct(r["recall"]), r["basis"] or "-", _scored_objects(r),
                      "-" if r["objects"] is None or r["setting"] == CONSENSUS else r["objects"],
                      pct((r.get("agreement") or {}).get("mean_iou")),
                      pct((r.get("agreement") or {}).get("recall_50"))])
              for r in report["table1"]]
    names = setting_names(report)
    timed = [n for n in names if n != CONSENSUS]  # the consensus has no time of its own
    table3 = [[row["scene"]] + [pct(row["settings"].get(n, {}).get("mean_iou")) for n in names]
              + [secs(row["settings"].get(n, {}).get("time_per_object")) for n in timed]
              for row in report["table3"]]
    _, workers = table_rows(report, "workers")
    series = {r["setting"]: r.get("gold_ious") or [] for r in report["table1"]}
    return {
        "title": report_title(report),
        "generated_at": report["generated_at"],
        "task_count": len(report["tasks"]),
        "table1": {"caption": "Table 1. Accuracy and efficiency by tool configuration and worker group",
                   "cls": "table1", "head": TABLE1_HEAD, "rows": table1},
        "table2": {"caption": TABLE2_CAPTION, "cls": "table2", "head": TABLE2_HEAD, "rows": table2_rows(report),
                   "note": _table2_note(report)},
        "table3": {"caption": "Table 3. Accuracy and efficiency per scene", "cls": "table3",
                   "head": ["Scene"] + [f"Mean IoU (%) {n}" for n in names] + [f"Time (s) {n}" for n in timed],
                   "rows": table3},
        "workers": {"caption": "Workers, best first", "cls": "workers", "head": WORKERS_HEAD,
                    "rows": [_cells(r) for r in workers]},
        "histogram": iou_histogram(series) if any(series.values()) else None,
        "agreement": worker_agreement(report["workers"]),
    }


def _table2_note(report: dict) -> str:
    b = report.get("table2_bootstrap") or {}
    if not b:
        return ""
    return (f"Intervals: {b['resamples']} bootstrap resamples (seed {b['seed']}) over objects for IoU, STD and "
            f"recall, over assignments for time and actions per object. Actions: the annotator's actions that "
            f"created or changed a box (key presses, drags, clicks, drawn boxes, accepted proposals, carries).")


def to_html_fragment(report: dict) -> str:
    """The report's body (intro, tables, plots) for a page to embed: the reviewer page shows it.
    Rendered by Django's template engine, so it comes back as safe (already escaped) text."""
    return render_to_string(BODY_TEMPLATE, report_context(report))


def to_html(report: dict) -> str:
    """A standalone HTML document (no external files): the same body in a page of its own."""
    return render_to_string(DOCUMENT_TEMPLATE, report_context(report))
