"""The QA report's plots: the numbers here, the SVG markup in templates (``templates/review/plots/``).

``iou_histogram`` and ``worker_agreement`` lay a plot out: every coordinate, size, colour and
label of every mark, coordinates already written as text (so the template prints them as they are,
whatever the locale). The templates only place those marks; names and labels are escaped there by
Django's autoescaping like any other text.
"""

from __future__ import annotations

import numpy as np
from django.template.loader import render_to_string

PALETTE = ("#4fb3ff", "#ff8a4f", "#7ad36b", "#d36bd0", "#e8d44d", "#6be3d6", "#ff5a7a", "#a0a0ff")
HISTOGRAM_TEMPLATE = "review/plots/iou_histogram.svg"
AGREEMENT_TEMPLATE = "review/plots/worker_agreement.svg"


def _f(v: float) -> str:
    """A coordinate as the SVG gets it: one decimal."""
    return f"{v:.1f}"


def iou_histogram(series: dict[str, list[float]], bins: int = 20, width: int = 640, height: int = 240) -> dict:
    """Grouped histogram of IoUs per setting, as the share of the setting's objects in each bin; IoU = 0
    (missed objects) gets its own bin on the left. One bar per setting and non-empty bin."""
    left, bottom, top, right = 44, 34, 12, 12
    names = [n for n in series if series[n]]
    plot_w, plot_h = width - left - right, height - top - bottom
    edges = np.linspace(0.0, 1.0, bins + 1)
    counts = {}
    for n in names:
        a = np.asarray(series[n], dtype=np.float64)
        h, _ = np.histogram(a[a > 0], bins=edges)
        counts[n] = np.concatenate([[int(np.sum(a <= 0))], h]) / max(a.size, 1)  # share of objects
    slots = bins + 1
    peak = max([float(c.max()) for c in counts.values()] + [0.05])
    slot_w = plot_w / slots
    bar_w = slot_w * 0.85 / max(len(names), 1)
    bars = []
    for k, n in enumerate(names):
        for s, v in enumerate(counts[n]):
            if v <= 0:
                continue
            h = plot_h * v / peak
            bars.append({"x": _f(left + s * slot_w + 0.075 * slot_w + k * bar_w), "y": _f(top + plot_h - h),
                         "width": _f(bar_w), "height": _f(h), "fill": PALETTE[k % len(PALETTE)],
                         "setting": n, "bin": s, "share": f"{100 * v:.1f}"})
    ticks = [(left + 0.5 * slot_w, "miss")] + [(left + slot_w * (1 + v * bins), f"{v:g}") for v in (0, 0.5, 1)]
    return {
        "width": str(width), "height": str(height), "bins": bins, "slots": slots, "bars": bars,
        "x_axis": {"x1": str(left), "y1": str(top + plot_h), "x2": str(left + plot_w), "y2": str(top + plot_h)},
        "y_axis": {"x1": str(left), "y1": str(top), "x2": str(left), "y2": str(top + plot_h)},
        "x_ticks": [{"x": _f(x), "y": str(height - bottom + 14), "text": text} for x, text in ticks],
        "x_label": {"x": _f(left + plot_w / 2), "y": str(height - 4)},
        "y_ticks": [{"x": str(left - 4), "y": _f(top + plot_h - plot_h * frac + 3), "text": f"{100 * peak * frac:.0f}%"}
                    for frac in (0.5, 1.0)],
        "legend": [{"box_x": str(left + 8), "box_y": str(top + 4 + 14 * k), "text_x": str(left + 22),
                    "text_y": str(top + 13 + 14 * k), "fill": PALETTE[k % len(PALETTE)], "setting": n}
                   for k, n in enumerate(names)],
    }


def worker_agreement(workers: list[dict], width: int = 640) -> dict:
    """Per worker, in rank order: mean IoU with the consensus (a bar, with a whisker of one STD either
    side, clipped to 0-100%) and recall at 0.5 (a dot). A worker without agreement figures gets a row
    with no marks."""
    row_h, left, right, top = 22, 170, 20, 20
    height = top + row_h * max(len(workers), 1) + 30
    plot_w = width - left - right
    rows = []
    for i, r in enumerate(workers):
        y = top + i * row_h
        a = r.get("agreement") or {}
        mean, std, rec = a.get("mean_iou"), a.get("std_iou"), a.get("recall_50")
        row = {"rank": r["rank"], "label": r["label"], "label_x": str(left - 6), "label_y": str(y + 14),
               "bar": None, "whisker": None, "dot": None}
        if mean is not None:
            row["bar"] = {"x": str(left), "y": str(y + 4), "width": _f(plot_w * mean), "height": "12",
                          "fill": PALETTE[0], "mean": f"{100 * mean:.1f}"}
            lo, hi = max(mean - (std or 0.0), 0.0), min(mean + (std or 0.0), 1.0)
            row["whisker"] = {"x1": _f(left + plot_w * lo), "x2": _f(left + plot_w * hi), "y": str(y + 10)}
        if rec is not None:
            row["dot"] = {"cx": _f(left + plot_w * rec), "cy": str(y + 10), "fill": PALETTE[1],
                          "recall": f"{100 * rec:.1f}"}
        rows.append(row)
    return {
        "width": str(width), "height": str(height), "rows": rows,
        "grid": [{"x": _f(left + plot_w * frac), "y1": str(top - 4), "y2": str(height - 26), "label_y": str(top - 8),
                  "text": f"{100 * frac:.0f}%"} for frac in (0.0, 0.5, 1.0)],
        "legend": {"bar_x": str(left), "bar_y": str(height - 20), "bar_fill": PALETTE[0], "bar_text_x": str(left + 14),
                   "text_y": str(height - 11), "dot_cx": str(left + 260), "dot_cy": str(height - 15),
                   "dot_fill": PALETTE[1], "dot_text_x": str(left + 268)},
    }


def iou_histogram_svg(series: dict[str, list[float]], **layout) -> str:
    """The histogram as a standalone SVG document fragment (the template the report pages include)."""
    return render_to_string(HISTOGRAM_TEMPLATE, {"plot": iou_histogram(series, **layout)})


def worker_agreement_svg(workers: list[dict], **layout) -> str:
    return render_to_string(AGREEMENT_TEMPLATE, {"plot": worker_agreement(workers, **layout)})
