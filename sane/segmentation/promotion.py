"""When a newly trained segmenter replaces the one a project uses: the promotion rule.

A model trained twice with other seeds scores differently on the same held-back frames; a
candidate that beats the current model by less than that spread has not shown it is better. So
a candidate (the mean over its seeds) is promoted when it is better than the current model on
some key by more than the spread, and worse on none by more than the spread. The spread of a key
is the larger of the candidate's seed spread, the current model's (when known) and ``min_margin``
(two seeds can agree by chance). Pure Python: no torch, no numpy; the inputs are score dicts
(``sane.bench.heldback.score_segmenter``).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field

from sane.errors import InputError

KEYS = ("oneclick_recall_50", "proposal_ap")
ONECLICK_SEGMENTERS = ("geometric", "learned", "hybrid")


def _value(scores: dict, key: str, what: str) -> float:
    v = scores.get(key) if isinstance(scores, dict) else None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{what} has no numeric {key!r} score (got {v!r})")
    return float(v)


def run_spread(seed_scores: list[dict]) -> dict[str, float]:
    """Per key, the sample standard deviation over the seeds' scores (0 for a single seed)."""
    if not seed_scores:
        raise InputError("no seed scores to take the spread of")
    out = {}
    for key in KEYS:
        values = [_value(s, key, f"seed {i}") for i, s in enumerate(seed_scores)]
        out[key] = statistics.stdev(values) if len(values) > 1 else 0.0
    return out


def best_seed(seed_scores: list[dict]) -> int:
    """Index of the seed to deploy when the candidate is promoted: the highest sum over KEYS
    (the first of equals)."""
    if not seed_scores:
        raise InputError("no seed scores to choose from")
    totals = [sum(_value(s, k, f"seed {i}") for k in KEYS) for i, s in enumerate(seed_scores)]
    return max(range(len(totals)), key=lambda i: (totals[i], -i))


@dataclass
class Decision:
    """Whether to promote, and why (for the run's result and the admin)."""

    promote: bool
    reasons: list[str] = field(default_factory=list)
    margins: dict[str, float] = field(default_factory=dict)  # candidate mean - current, per key
    spread: dict[str, float] = field(default_factory=dict)  # the margin a key must clear
    candidate: dict[str, float] = field(default_factory=dict)  # the candidate's mean per key
    current: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"promote": self.promote, "reasons": list(self.reasons), "margins": dict(self.margins),
                "spread": dict(self.spread), "candidate": dict(self.candidate), "current": dict(self.current)}


def decide(current: dict, candidate_seeds: list[dict], *, current_spread: dict | None = None,
           min_margin: float = 0.01) -> Decision:
    """Promote the candidate (scored once per seed) over ``current``? See the module docstring."""
    if not candidate_seeds:
        raise InputError("the candidate has no seed scores")
    if not min_margin >= 0:
        raise InputError(f"min_margin must be >= 0, got {min_margin}")
    seeds = run_spread(candidate_seeds)
    cur = {k: _value(current, k, "the current model") for k in KEYS}
    cand = {k: statistics.fmean(_value(s, k, f"seed {i}") for i, s in enumerate(candidate_seeds)) for k in KEYS}
    margins, spread, reasons = {}, {}, []
    for key in KEYS:
        other = float((current_spread or {}).get(key) or 0.0)
        spread[key] = max(seeds[key], other, float(min_margin))
        margins[key] = cand[key] - cur[key]
        verdict = ("better" if margins[key] > spread[key] else
                   "worse" if margins[key] < -spread[key] else "within the spread")
        reasons.append(f"{key}: candidate {cand[key]:.4f} (mean of {len(candidate_seeds)} seeds) vs current "
                       f"{cur[key]:.4f}: {margins[key]:+.4f}, spread {spread[key]:.4f}: {verdict}")
    better = [k for k in KEYS if margins[k] > spread[k]]
    worse = [k for k in KEYS if margins[k] < -spread[k]]
    promote = bool(better) and not worse
    if promote:
        reasons.append(f"promoted: better on {', '.join(better)} by more than the spread, worse on none")
    elif worse:
        reasons.append(f"not promoted: worse on {', '.join(worse)} by more than the spread")
    else:
        reasons.append("not promoted: better on no key by more than the spread")
    return Decision(promote, reasons, margins, spread, cand, cur)


def choose_oneclick(scores_by_name: dict[str, dict], spread: float) -> str:
    """What one-click uses with a model: "geometric" unless "learned" or "hybrid" beats it in
    one-click recall at 0.5 by more than ``spread``; between those, the higher recall wins and
    then the higher mean IoU."""
    if "geometric" not in scores_by_name:
        raise InputError("choose_oneclick needs the geometric segmenter's scores")
    base = _value(scores_by_name["geometric"], "oneclick_recall_50", "geometric")
    better = [n for n in ONECLICK_SEGMENTERS[1:] if n in scores_by_name
              and _value(scores_by_name[n], "oneclick_recall_50", n) - base > float(spread)]
    if not better:
        return "geometric"
    return max(better, key=lambda n: (_value(scores_by_name[n], "oneclick_recall_50", n),
                                      _value(scores_by_name[n], "oneclick_mean_iou", n)))


def deployed_scores(scores_by_name: dict[str, dict], spread: float = 0.0) -> dict:
    """The scores of what a model changes when deployed, from ``heldback.score_model``: one-click
    with the segmenter ``choose_oneclick`` picks, proposals scored by the model ("learned")."""
    chosen = choose_oneclick(scores_by_name, spread)
    return {"oneclick_recall_50": _value(scores_by_name[chosen], "oneclick_recall_50", chosen),
            "proposal_ap": _value(scores_by_name.get("learned"), "proposal_ap", "learned"),
            "oneclick_segmenter": chosen}


@dataclass
class Judgement:
    """A run's candidates (one model per seed) judged against what the project uses now."""

    decision: Decision
    deployed: list[dict]  # per seed: deployed_scores of its model
    best: int  # index of the seed to deploy when promoted (best_seed)
    oneclick_spread: float  # the recall margin a learned or hybrid one-click had to clear

    def to_dict(self) -> dict:
        return {"decision": self.decision.to_dict(), "deployed": list(self.deployed), "best": self.best,
                "oneclick_spread": self.oneclick_spread}


def judge(current: dict, seed_scores_by_name: list[dict], *, current_spread: dict | None = None,
          min_margin: float = 0.01) -> Judgement:
    """``seed_scores_by_name``: one ``heldback.score_model`` output per seed. Each model is deployed
    with the one-click segmenter that beats geometric by more than the seeds' recall spread, then
    the seeds' mean is compared with ``current`` (``decide``)."""
    if not seed_scores_by_name:
        raise InputError("the candidate has no seed scores")
    spread = float(min_margin)
    for name in ONECLICK_SEGMENTERS[1:]:
        runs = [s[name] for s in seed_scores_by_name if name in s]
        if runs:
            spread = max(spread, run_spread(runs)["oneclick_recall_50"])
    deployed = [deployed_scores(s, spread) for s in seed_scores_by_name]
    decision = decide(current, deployed, current_spread=current_spread, min_margin=min_margin)
    return Judgement(decision, deployed, best_seed(deployed), spread)
