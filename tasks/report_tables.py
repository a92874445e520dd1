"""The QA report's tables as rows of text, and the CSV and JSON outputs (``tasks.reports`` builds the data).

One place turns a report's figures into cells (percentages with two decimals, seconds, ``-`` for
none): the CSV and the HTML tables both read ``table_rows``.
"""

from __future__ import annotations

import csv
import io
import json

from tasks.configurations import configuration_order

CONSENSUS = "consensus"
# table2 comes last so the sections that were there before keep their place in the CSV
TABLES = ("table1", "table3", "workers", "tasks", "table2")


def pct(v) -> str:
    return "-" if v is None else f"{100.0 * v:.2f}"


def secs(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def setting_name(tool_config: str, group: str) -> str:
    return f"{tool_config} ({group})"


def setting_order(name: str) -> tuple:
    """Sort key of a setting "configuration (group)": the configurations in the paper's order, then the
    group; the consensus last."""
    if name == CONSENSUS:
        return (1, (), "")
    configuration, _, group = name.rpartition(" (")
    return (0, configuration_order(configuration), group)


def setting_names(report: dict) -> list[str]:
    """Every setting that has a Table 3 column, in order."""
    return sorted({n for row in report["table3"] for n in row["settings"]}, key=setting_order)


def ratio(v) -> str:
    """A ratio (actions per object, a speed-up) with two decimals."""
    return "-" if v is None else f"{v:.2f}"


def _bounds(ci, cell) -> list[str]:
    return [cell(None), cell(None)] if ci is None else [cell(ci[0]), cell(ci[1])]


TABLE2_MEASURES = (("time_per_object", "time", "s", secs), ("mean_iou", "mean_iou", "pct", pct),
                   ("std_iou", "std_iou", "pct", pct), ("recall", "recall", "pct", pct),
                   ("actions_per_object", "actions_per_object", "", ratio), ("speedup_time", "speedup_time", "", ratio),
                   ("speedup_actions", "speedup_actions", "", ratio))


def table2_cells(r: dict) -> list:
    """A Table 2 row's measures: value, lower and upper bound of each (``TABLE2_MEASURES``)."""
    out = []
    for key, _, _, cell in TABLE2_MEASURES:
        out += [cell(r.get(key)), *_bounds(r.get(f"{key}_ci"), cell)]
    return out


def table_rows(report: dict, name: str) -> tuple[list[str], list[list]]:
    """(header, rows) of one table, as the CSV writes them."""
    if name == "table1":
        head = ["setting", "tool_config", "group", "assignments", "workers", "objects", "time_s",
                "mean_iou_pct", "std_iou_pct", "recall_pct", "basis", "agreement_iou_pct", "agreement_recall_pct"]
        rows = []
        for r in report["table1"]:
            a = r.get("agreement") or {}
            rows.append([r["setting"], r["tool_config"], r["group"], r["assignments"], r["workers"], r["objects"],
                         secs(r["time_per_object"]), pct(r["mean_iou"]), pct(r["std_iou"]), pct(r["recall"]),
                         r["basis"], pct(a.get("mean_iou")), pct(a.get("recall_50"))])
        return head, rows
    if name == "table3":
        names = setting_names(report)
        head = ["scene"] + [f"{n} mean_iou_pct" for n in names] + [f"{n} time_s" for n in names]
        rows = []
        for row in report["table3"]:
            s = row["settings"]
            rows.append([row["scene"]] + [pct(s.get(n, {}).get("mean_iou")) for n in names]
                        + [secs(s.get(n, {}).get("time_per_object")) for n in names])
        return head, rows
    if name == "workers":
        head = ["rank", "worker", "group", "assignments", "objects", "time_s", "agreement_iou_pct",
                "agreement_std_pct", "agreement_recall_pct", "gold_iou_pct", "gold_std_pct", "gold_recall_pct",
                "trust", "id_switches", "actions_per_object", "simulated"]
        rows = []
        for r in report["workers"]:
            a, g = r.get("agreement") or {}, r.get("gold") or {}
            rows.append([r["rank"], r["label"], r["group"], r["assignments"], r["objects"], secs(r["time_per_object"]),
                         pct(a.get("mean_iou")), pct(a.get("std_iou")), pct(a.get("recall_50")),
                         pct(g.get("mean_iou")), pct(g.get("std_iou")), pct(g.get("recall_50")),
                         "-" if r["trust"] is None else f"{r['trust']:.3f}",
                         r["tracks"].get("agreement_tracks", {}).get("id_switches", 0),
                         ratio(r.get("actions_per_object")), "yes" if r.get("simulated") else "no"])
        return head, rows
    if name == "table2":
        head = ["setting", "configuration", "group", "assignments", "workers", "simulated_workers", "objects",
                "basis"]
        for _, label, unit, _ in TABLE2_MEASURES:
            suffix = f"_{unit}" if unit else ""
            head += [f"{label}{suffix}", f"{label}_lo{suffix}", f"{label}_hi{suffix}"]
        rows = [[r["setting"], r["configuration"], r["group"], r["assignments"], r["workers"], r["simulated_workers"],
                 r["objects"], r["basis"], *table2_cells(r)] for r in report.get("table2", [])]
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
        head, rows = table_rows(report, name)
        if not table:
            out.writerow(["table", name])
        out.writerow(head)
        out.writerows(rows)
        if not table:
            out.writerow([])
    return buf.getvalue()


def to_json(report: dict) -> str:
    return json.dumps(report, indent=1, allow_nan=False)
