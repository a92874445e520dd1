"""The QA report's tables as rows of text, and the CSV and JSON outputs (``tasks.reports`` builds the data).

One place turns a report's figures into cells (percentages with two decimals, seconds, ``-`` for
none): the CSV and the HTML tables both read ``table_rows``.
"""

from __future__ import annotations

import csv
import io
import json

CONSENSUS = "consensus"
TABLES = ("table1", "table3", "workers", "tasks")


def pct(v) -> str:
    return "-" if v is None else f"{100.0 * v:.2f}"


def secs(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def setting_name(tool_config: str, group: str) -> str:
    return f"{tool_config} ({group})"


def setting_names(report: dict) -> list[str]:
    """Every setting that has a Table 3 column, in order."""
    return sorted({n for row in report["table3"] for n in row["settings"]})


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
                "trust", "id_switches"]
        rows = []
        for r in report["workers"]:
            a, g = r.get("agreement") or {}, r.get("gold") or {}
            rows.append([r["rank"], r["label"], r["group"], r["assignments"], r["objects"], secs(r["time_per_object"]),
                         pct(a.get("mean_iou")), pct(a.get("std_iou")), pct(a.get("recall_50")),
                         pct(g.get("mean_iou")), pct(g.get("std_iou")), pct(g.get("recall_50")),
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
