"""Table 2 of the QA report: each tool configuration by worker group, with 95 % bootstrap intervals and
the speed-up over ``baseline``.

A row pools the assignments of one setting (configuration and group, as Table 1) over the
project's latest QA reports:

- time per object: the assignments' seconds over their objects (``tasks.timing``);
- mean IoU, STD, recall@0.5: the pooled per-object IoUs, by the shared rule (``sane.metrics``),
  against gold where the group had gold objects, else against the consensus (as Table 1);
- actions per object: the assignments' action events over their objects (``tasks.effort``); an
  assignment with no action event at all (made before the tool recorded actions, or by a client that
  sends none) is left out rather than counted as no effort;
- the 95 % interval of each: the 2.5th and 97.5th percentiles of ``RESAMPLES`` bootstrap resamples,
  seeded per row from ``SEED`` and the row's name (the same report gives the same intervals).
  Per-object measures (IoU, STD, recall) resample objects; per-assignment measures (time and
  actions per object, ratios of sums) resample assignments, since one worker's objects are not
  independent of each other in time or effort;
- speed-up over baseline: the same group's baseline time (actions) per object over this row's; its
  interval comes from the two rows' own (independent) resamples, taken draw by draw.
"""

from __future__ import annotations

import zlib

import numpy as np

RESAMPLES = 2000
SEED = 2024
CHUNK = 250  # resamples per block: bounds the memory of a (resamples, objects) array
BASELINE = "baseline"


def _percentiles(values: np.ndarray) -> list[float] | None:
    values = values[np.isfinite(values)]
    if not values.size:
        return None
    lo, hi = np.percentile(values, [2.5, 97.5])
    return [float(lo), float(hi)]


def iou_resamples(ious, rng: np.random.Generator, resamples: int = RESAMPLES) -> dict[str, np.ndarray]:
    """Mean IoU and STD (over IoU > 0) and recall@0.5 (over all) of ``resamples`` resamples of the objects."""
    a = np.asarray(ious, dtype=np.float64).reshape(-1)
    out = {"mean_iou": [], "std_iou": [], "recall": []}
    for start in range(0, resamples, CHUNK):
        r = a[rng.integers(0, a.size, size=(min(CHUNK, resamples - start), a.size))]
        pos = r > 0
        count = pos.sum(axis=1)
        safe = np.maximum(count, 1)
        mean = np.where(pos, r, 0.0).sum(axis=1) / safe
        var = np.where(pos, (r - mean[:, None]) ** 2, 0.0).sum(axis=1) / safe
        out["mean_iou"].append(np.where(count > 0, mean, 0.0))
        out["std_iou"].append(np.where(count > 0, np.sqrt(var), 0.0))
        out["recall"].append((r >= 0.5).mean(axis=1))
    return {k: np.concatenate(v) for k, v in out.items()}


def ratio_resamples(pairs, rng: np.random.Generator, resamples: int = RESAMPLES) -> np.ndarray:
    """Sum of numerators over sum of denominators of ``resamples`` resamples of the (num, den) pairs
    (NaN where a resample has no denominator)."""
    p = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
    idx = rng.integers(0, p.shape[0], size=(resamples, p.shape[0]))
    num, den = p[idx, 0].sum(axis=1), p[idx, 1].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.nan)


def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng([SEED, zlib.crc32(name.encode())])


def _ratio(pairs) -> float | None:
    p = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
    den = p[:, 1].sum()
    return float(p[:, 0].sum() / den) if den > 0 else None


def table2_row(name: str, configuration: str, group: str, figures: dict, pool, simulated: set) -> tuple[dict, dict]:
    """One row (without the speed-ups) and its resamples (for the speed-ups). ``figures``: Table 1's
    figures of the setting (``tasks.reports._row_figures``); ``pool``: its ``_Pool``; ``simulated``:
    the person keys of simulated annotators."""
    rng = _rng(name)
    basis = figures["basis"]
    ious = pool.gold if basis == "gold" else pool.agree if basis == "agreement" else []
    row = {"setting": name, "configuration": configuration, "group": group,
           "assignments": figures["assignments"], "workers": figures["workers"],
           "simulated_workers": len(pool.people & simulated), "objects": figures["objects"], "basis": basis,
           "scored_objects": len(ious)}
    draws: dict[str, np.ndarray] = {}
    if len(ious):
        draws.update(iou_resamples(ious, rng))
    for key in ("mean_iou", "std_iou", "recall"):
        row[key] = figures[key]
        row[f"{key}_ci"] = _percentiles(draws[key]) if key in draws else None
    for key, pairs in (("time_per_object", pool.time_pairs), ("actions_per_object", pool.action_pairs)):
        row[key] = _ratio(pairs) if pairs else None
        if row[key] is not None:
            draws[key] = ratio_resamples(pairs, rng)
        row[f"{key}_ci"] = _percentiles(draws[key]) if key in draws else None
    return row, draws


def add_speedups(rows: list[dict], draws: dict[str, dict]) -> None:
    """Each row's speed-up over the same group's baseline: baseline / row, for time and actions."""
    base = {r["group"]: r for r in rows if r["configuration"] == BASELINE}
    for r in rows:
        b = base.get(r["group"])
        for key, measure in (("speedup_time", "time_per_object"), ("speedup_actions", "actions_per_object")):
            r[key], r[f"{key}_ci"] = None, None
            if b is None or not r[measure] or b[measure] is None:
                continue
            r[key] = b[measure] / r[measure]
            mine, theirs = draws[r["setting"]].get(measure), draws[b["setting"]].get(measure)
            if mine is not None and theirs is not None:
                with np.errstate(divide="ignore", invalid="ignore"):
                    r[f"{key}_ci"] = _percentiles(np.where(mine > 0, theirs / mine, np.nan))


def build_table2(settings: dict, figures_of, order, simulated: set) -> tuple[list[dict], dict]:
    """Table 2's rows, in Table 1's order, and how the intervals were made. ``settings``: setting
    name -> ``_Pool``; ``figures_of(pool)``: Table 1's figures of a pool; ``order``: sort key of a
    name; ``simulated``: the person keys of simulated annotators."""
    rows, draws = [], {}
    for name in sorted(settings, key=order):
        configuration, group = name.rsplit(" (", 1)
        row, d = table2_row(name, configuration, group.rstrip(")"), figures_of(settings[name]), settings[name],
                            simulated)
        rows.append(row)
        draws[name] = d
    add_speedups(rows, draws)
    method = {"resamples": RESAMPLES, "seed": SEED, "interval": "95% percentile bootstrap",
              "over": {"mean_iou": "objects", "std_iou": "objects", "recall": "objects",
                       "time_per_object": "assignments", "actions_per_object": "assignments"},
              "speedup": f"{BASELINE} of the same group / the row, paired resamples"}
    return rows, method
