"""The paper's seconds per object (SAnE, Tables 1 and 2) and the one time scale that meets them.

The KLM (``sane.effort.costs``) prices a practised user's keys, drags and looks; the paper's people
also read the scene, hesitated, zoomed and turned the 3D view in ways no operator list holds. One
factor, ``TIME_SCALE``, takes the model's seconds to the paper's: fitted once so that the skilled
``baseline`` pooled over the real folders is Table 1's 29.00 s (``scripts/fit_effort_scale.py``),
then never touched to meet another figure. Every other configuration, and the crowd, is a
prediction: a ratio between two configurations does not depend on the scale at all.
"""

from __future__ import annotations

from sane.errors import InputError

# Seconds per object: Table 1 (skilled, baseline and full features) and Table 2 (crowd, the ablation).
PAPER_SECONDS = {
    "skilled": {"baseline": 29.00, "full": 9.48},
    "crowd": {"baseline": 42.10, "oneclick": 19.64, "motion": 13.43, "guided": 11.29, "full": 14.44},
}
PAPER_BASELINE = PAPER_SECONDS["skilled"]["baseline"]

# Fitted by scripts/fit_effort_scale.py: 29.00 s over the skilled baseline's model seconds per
# object, pooled over the 434 objects of the five real folders of ../shared/data (KITTI object,
# object_extra and tracking, nuScenes, aiMotive): 5.6639 s, so 5.1202 (see README, "Effort").
TIME_SCALE = 5.1202


def fit_time_scale(baseline_seconds_per_object: float) -> float:
    """The factor that makes the skilled baseline's model seconds per object the paper's 29.00 s."""
    s = float(baseline_seconds_per_object)
    if not s > 0:
        raise InputError(f"the baseline's seconds per object must be positive, got {s}")
    return PAPER_BASELINE / s


def scaled(seconds: float, scale: float = TIME_SCALE) -> float:
    return round(float(seconds) * float(scale), 2)


def paper_comparison(seconds_per_object: dict, profile: str, scale: float = TIME_SCALE) -> dict:
    """Per configuration of ``seconds_per_object`` (model seconds): the paper's seconds and ratio
    to its baseline, where the paper has them, beside the model's scaled seconds and ratio."""
    paper = PAPER_SECONDS.get(profile, {})
    base_model = seconds_per_object.get("baseline")
    out = {}
    for name, sec in seconds_per_object.items():
        entry = {"model_seconds": scaled(sec, scale),
                 "model_ratio": round(sec / base_model, 3) if base_model else None}
        if name in paper:
            entry["paper_seconds"] = paper[name]
            entry["paper_ratio"] = round(paper[name] / paper["baseline"], 3)
        out[name] = entry
    return out
