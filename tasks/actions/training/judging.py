"""A finished run's candidates judged on the project's held-back frames, and what follows: the best
seed's model promoted (or not), what one-click uses with it, the others marked not promoted.

Every candidate (one model per seed) is scored with ``heldback.score_model`` (geometric, learned,
hybrid). What a model changes when deployed is its one-click segmenter's recall and its proposal
AP (``promotion.deployed_scores``). The current model is scored again on the same frames, as it is
deployed (its own one-click segmenter); with no active model it is the geometric segmenter.
``promotion.decide`` compares the candidates' mean with it, beyond the run-to-run spread.
A pinned active model stays: the decision is recorded ("pinned") and nothing switches.
"""

from __future__ import annotations

import tempfile

from django.db import transaction

from sane.bench.heldback import score_model
from sane.segmentation import promotion
from sane.segmentation.base import LEARNED_SEGMENTERS, default_model_path
from tasks.actions import precompute
from tasks.actions.training import files, registry
from tasks.models import SegmenterModel, TrainingRun

GEOMETRIC = "geometric"


def _as_deployed(raw: dict, oneclick: str) -> dict:
    """Scores of a model deployed with the one-click segmenter ``oneclick``."""
    return {"oneclick_recall_50": raw[oneclick]["oneclick_recall_50"], "proposal_ap": raw["learned"]["proposal_ap"],
            "oneclick_segmenter": oneclick}


def score_candidates(run: TrainingRun, frames, models: dict[int, SegmenterModel], saved: dict, save) -> dict:
    """{seed: score_model output} of each candidate; ``saved`` holds those scored before a kill,
    ``save(scores)`` keeps each new one at once (the job may die between two candidates)."""
    out = {int(k): v for k, v in (saved or {}).items()}
    with tempfile.TemporaryDirectory(prefix=f"sane-run-{run.pk}-") as tmp:
        for seed, model in models.items():
            if seed not in out:
                out[seed] = score_model(frames, files.local_model_file(model, tmp))
                save({str(k): v for k, v in out.items()})
    return out


def _shipped_scorer_path():
    """The shipped model that scores proposals of a project with no active model, or None
    (SANE_PROPOSAL_SCORER=none: the geometric confidence ranks them)."""
    name = precompute.scorer_name()
    return default_model_path(name) if name in LEARNED_SEGMENTERS else None


def score_current(frames, current: SegmenterModel | None, raw_any: dict) -> tuple[str, dict, dict | None]:
    """(name, deployed scores, spread) of what the project uses now, on the same frames. With no
    active model that is today's default: geometric one-click, proposals ranked by the shipped
    scorer (``SANE_PROPOSAL_SCORER``)."""
    if current is None:
        geo = raw_any[GEOMETRIC]
        shipped = _shipped_scorer_path()
        if shipped is None:
            return GEOMETRIC, {k: geo[k] for k in promotion.KEYS} | {"oneclick_segmenter": GEOMETRIC}, None
        ap = score_model(frames, shipped)["learned"]["proposal_ap"]
        return (f"{GEOMETRIC} + shipped {precompute.scorer_name()}",
                {"oneclick_recall_50": geo["oneclick_recall_50"], "proposal_ap": ap, "oneclick_segmenter": GEOMETRIC},
                None)
    with tempfile.TemporaryDirectory(prefix="sane-current-") as tmp:
        raw = score_model(frames, files.local_model_file(current, tmp))
    oneclick = current.oneclick_segmenter if current.oneclick_segmenter in promotion.ONECLICK_SEGMENTERS else GEOMETRIC
    spread = (current.scores or {}).get("spread")
    return f"{current.loss}-{current.version[:12]}", _as_deployed(raw, oneclick), spread


def judge(run: TrainingRun, frames, models: dict[int, SegmenterModel], raw: dict[int, dict],
          min_margin: float) -> dict:
    """Decide, promote or not, and record it all on the models; returns the judging part of the result."""
    project = run.project
    seeds = sorted(models)
    raws = [raw[s] for s in seeds]
    current = registry.active_model(project)
    current_name, current_scores, current_spread = score_current(frames, current, raws[0])
    verdict = promotion.judge(current_scores, raws, current_spread=current_spread, min_margin=min_margin)
    decision, oc_spread = verdict.decision, verdict.oneclick_spread
    deployed = dict(zip(seeds, verdict.deployed))
    best = seeds[verdict.best]
    pinned = bool(current is not None and current.pinned)
    promoted = decision.promote and not pinned and not (current is not None and current.pk == models[best].pk)
    outcome = ("promoted" if promoted else "pinned" if decision.promote and pinned
               else "kept" if decision.promote else "not promoted")
    with transaction.atomic():
        for s in seeds:
            model = SegmenterModel.objects.select_for_update().get(pk=models[s].pk)
            model.oneclick_segmenter = deployed[s]["oneclick_segmenter"]
            model.scores = {"heldback": raw[s], "deployed": deployed[s], "spread": decision.spread,
                            "frames": len(frames), "run": run.pk, "seed": s, "current": current_name,
                            "decision": decision.to_dict()}
            fields = ["oneclick_segmenter", "scores"]
            if current is None or model.pk != current.pk:  # a retrain identical to the active model leaves it be
                model.status = (SegmenterModel.Status.PROMOTED if promoted and s == best else
                                SegmenterModel.Status.CANDIDATE if outcome == "pinned" and s == best
                                else SegmenterModel.Status.REJECTED)
                fields.append("status")
            model.save(update_fields=fields)
        if promoted:
            registry.activate(models[best], f"promoted by training run {run.pk} (seed {best}): "
                                            + decision.reasons[-1])
    winner = models[best]
    return {
        "outcome": outcome, "promoted": winner.version if promoted else None,
        "best_seed": best, "best_model": winner.pk, "oneclick_segmenter": deployed[best]["oneclick_segmenter"],
        "current": {"name": current_name, "model": None if current is None else current.pk,
                    "pinned": pinned, "scores": current_scores, "spread": current_spread},
        "candidates": {str(s): {"model": models[s].pk, "version": models[s].version, "deployed": deployed[s]}
                       for s in seeds},
        "decision": decision.to_dict(), "oneclick_spread": oc_spread,
    }
