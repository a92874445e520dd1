"""``python -m sane.bench effort --data DIR``: how many actions and seconds an object costs, per tool configuration.

The simulated annotator (``sane.effort.policy``) annotates every scored object of every reference
track of DIR under each configuration (``sane.configurations``), the engine giving the assists
(``sane.effort.run``). Per configuration:

- ``actions_per_object``: actions until the BEV IoU with what the annotator sees reaches
  ``--target`` (the 3D-box counterpart of NoC@85 in interactive segmentation), counted as the tool
  records them (``tasks.effort``): the frame change's carry key is one action shared by the boxes
  it carried. ``policy_actions_per_object`` counts the policy's own steps, a per-object select of
  a carried box included.
- ``seconds_per_object``: the KLM time model (``sane.effort.costs``: the hands' keys and drags,
  the eyes' search and checks); frame changes are counted apart, in ``frame_seconds``.
  ``seconds_per_object_scaled``: the same times the one ``time_scale`` (``sane.effort.paper``) that
  makes the skilled baseline the paper's 29.00 s; ``looking_seconds_per_object``: the part of
  ``seconds_per_object`` spent finding the object and looking its box over; ``paper``: per
  configuration the model's scaled seconds and ratio to its baseline beside the paper's (Table 1
  skilled, Table 2 crowd) where it has them.
- the final ``mean_iou`` and recalls against the reference (the shared protocol), and all of it
  per class.

Keyframe interpolation (``sane.effort.keyframes``): where the configuration offers it (``motion``,
``guided``, ``full``: the tool's K), the annotator fixes keyframes every ``--keyframe-every`` frames
of a track (and its last frame), presses K once per pair and checks the filled boxes; ``assists``
and ``actions_by_kind`` then hold ``interpolate`` (filled boxes; K presses) and ``confirm``
(Shift+K) where used, and ``interpolation`` says which configurations used it with which method.
It is off unless ``--interpolation`` is given: the default keeps the frame-by-frame carry everywhere
(on KITTI tracking interpolation saved actions with the motion model, not with guided tracking).

Image click (``--image-click``, off by default): where the annotator would one-click an object that a
camera of the frame sees, they click in the image where it shows (the same cost as a one-click);
``assists`` then counts ``image_click`` apart from the point-cloud ``oneclick`` (frames without an
image, and failed image clicks).

``speedup_actions`` = actions(baseline) / actions(full). ``failures``: per configuration and
assist, how often the assist's box was not already good enough (``ok``: it reached the target with
no edit), by class, range band and track age (frames the track already had a box), with the
actions it cost.
"""

from __future__ import annotations

import numpy as np

from sane.configurations import CONFIGURATIONS, features_of
from sane.effort.correct import DEFAULT_BUDGET, DEFAULT_TARGET
from sane.effort.costs import seconds
from sane.effort.keyframes import DEFAULT_KEYFRAME_EVERY, interpolation_method
from sane.effort.paper import TIME_SCALE, paper_comparison, scaled
from sane.effort.profiles import PROFILES, get_profile
from sane.effort.run import effort_records
from sane.errors import InputError
from sane.io import load_dataset
from sane.metrics import class_group, summarize_ious
from sane.metrics import range_band as metrics_range_band

# "interpolate": a filled box; "track": an accepted whole-track pre-label's (the auto tool)
ASSISTS = ("carry", "proposal", "oneclick", "draw", "interpolate", "image_click", "track")
RANGE_BANDS = (10.0, 20.0, 30.0, 40.0)  # metres: 0-10, 10-20, 20-30, 30-40, 40+
AGE_BANDS = ((0, 0, "0"), (1, 1, "1"), (2, 2, "2"), (3, 5, "3-5"), (6, 10**9, "6+"))


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="a labelled data folder (any supported layout)")
    parser.add_argument("--target", type=float, default=DEFAULT_TARGET,
                        help=f"BEV IoU with the seen box that ends the edits (default {DEFAULT_TARGET})")
    parser.add_argument("--min-points", type=int, default=20, help="points a scored box needs (default 20)")
    parser.add_argument("--profile", default="skilled", choices=sorted(PROFILES), help="annotator profile")
    parser.add_argument("--seed", type=int, default=0, help="seed of perception and hand noise")
    parser.add_argument("--budget", type=int, default=DEFAULT_BUDGET, help="actions at most per object")
    parser.add_argument("--configurations", default=",".join(CONFIGURATIONS),
                        help="comma-separated subset of " + ",".join(CONFIGURATIONS))
    parser.add_argument("--keyframe-every", type=int, default=DEFAULT_KEYFRAME_EVERY,
                        help=f"keyframes every k frames of a track, where interpolation is offered "
                             f"(default {DEFAULT_KEYFRAME_EVERY})")
    parser.add_argument("--interpolation", action="store_true",
                        help="the annotator uses keyframe interpolation where the configuration offers it "
                             "(off by default: on KITTI tracking it saves actions with the motion model but "
                             "not with guided tracking; see sane.effort.run)")
    parser.add_argument("--image-click", action="store_true",
                        help="where a configuration one-clicks an object a camera of the frame sees, the "
                             "annotator clicks in the image instead (frames without images: in the points)")
    parser.add_argument("--no-interpolation", action="store_true",
                        help="carry frame by frame everywhere (the default; overrides --interpolation)")


def range_band(r: float) -> str:
    return metrics_range_band(r, RANGE_BANDS)


def age_band(age: int) -> str:
    return next(name for lo, hi, name in AGE_BANDS if lo <= age <= hi)


def _mean(values) -> float:
    return round(float(np.mean(values)), 4) if len(values) else 0.0


def _effort(recs: list[dict]) -> dict:
    """The figures of a set of records (one configuration, or one class of it)."""
    iou = summarize_ious([r["iou"] for r in recs])
    return {
        "objects": len(recs),
        "actions_per_object": _mean([r["tool_actions"] for r in recs]),
        "policy_actions_per_object": _mean([r["actions"] for r in recs]),
        "seconds_per_object": _mean([r["seconds"] for r in recs]),
        "seconds_per_object_scaled": scaled(_mean([r["seconds"] for r in recs])),
        "looking_seconds_per_object": _mean([r.get("looking", 0.0) for r in recs]),
        "mean_iou": round(iou["mean_iou"], 4), "std_iou": round(iou["std_iou"], 4),
        "recall_50": round(iou["recall_50"], 4), "recall_70": round(iou["recall_70"], 4),
        "reached": _mean([r["reached"] for r in recs]),
        "heading_flipped": _mean([r["flipped"] for r in recs]),
    }


def _per_class(recs: list[dict]) -> dict:
    groups: dict[str, list] = {}
    for r in recs:
        groups.setdefault(r["class"], []).append(r)
        if class_group(r["class"]) == "vehicle":
            groups.setdefault("vehicle", []).append(r)
    return {cls: _effort(g) for cls, g in sorted(groups.items())}


def _breakdown(recs: list[dict], key) -> dict:
    groups: dict[str, list] = {}
    for r in recs:
        groups.setdefault(key(r), []).append(r)
    return {k: {"n": len(g), "ok": _mean([r["start_iou_seen"] >= r["target"] for r in g]),
                "start_iou": _mean([r["start_iou_seen"] for r in g]), "actions": _mean([r["tool_actions"] for r in g])}
            for k, g in sorted(groups.items())}


def _counts(keys) -> dict:
    out: dict[str, int] = {}
    for k in keys:
        out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items()))


def _failures(recs: list[dict]) -> dict:
    """Per assist: how often its box was not good enough as it came, and where."""
    out = {}
    for assist in ASSISTS:
        mine = [r for r in recs if r["assist"] == assist]
        tried = [r for r in recs if assist in r["failed"]]
        if not mine and not tried:
            continue
        entry = _breakdown(mine, lambda r: "all").get("all", {"n": 0, "ok": 0.0, "start_iou": 0.0, "actions": 0.0})
        entry["no_box"] = len(tried)
        entry["by_class"] = _breakdown(mine, lambda r: r["class"])
        entry["by_range"] = _breakdown(mine, lambda r: range_band(r["range"]))
        if assist in ("carry", "interpolate"):
            entry["by_age"] = _breakdown(mine, lambda r: age_band(r["age"]))
            entry["by_gap"] = _breakdown(mine, lambda r: str(r["gap"]))
        if tried:
            entry["no_box_by_class"] = _counts(r["class"] for r in tried)
            entry["no_box_by_range"] = _counts(range_band(r["range"]) for r in tried)
        out[assist] = entry
    return out


def summarize(records: list[dict], frame_changes: dict, target: float, profile,
              keyframe_every: int | None = None, image_click: bool = False) -> dict:
    """The benchmark's JSON object from ``effort_records``' output (``image_click``: the run
    clicked in images, ``--image-click``; adds ``"image_click": true`` and the assist's count)."""
    names = list(frame_changes)
    out = {"objects": 0, "target": target, "profile": get_profile(profile).name, "configurations": {},
           "failures": {}}
    frame_s = seconds("frame", get_profile(profile))
    for name in names:
        recs = [dict(r, target=target) for r in records if r["config"] == name]
        out["objects"] = len(recs)
        entry = _effort(recs)
        entry["assists"] = {a: sum(r["assist"] == a for r in recs) for a in ASSISTS[:4]}
        if any(r["assist"] == "interpolate" for r in recs):
            entry["assists"]["interpolate"] = sum(r["assist"] == "interpolate" for r in recs)
        if image_click:
            entry["assists"]["image_click"] = sum(r["assist"] == "image_click" for r in recs)
        if "tracks" in features_of(name):
            entry["assists"]["track"] = sum(r["assist"] == "track" for r in recs)
        kinds = sorted({k for r in recs for k in r["kinds"]})
        entry["actions_by_kind"] = {k: _mean([r["kinds"].get(k, 0) for r in recs]) for k in kinds}
        entry["frame_changes"] = frame_changes[name]
        entry["frame_seconds"] = round(frame_changes[name] * frame_s, 2)
        entry["per_class"] = _per_class(recs)
        out["configurations"][name] = entry
        out["failures"][name] = _failures(recs)
    used = {n: interpolation_method(features_of(n)) for n in names if keyframe_every is not None}
    out["interpolation"] = {"keyframe_every": keyframe_every,
                            "methods": {n: m for n, m in used.items() if m is not None}}
    if image_click:
        out["image_click"] = True
    conf = out["configurations"]
    out["time_scale"] = round(TIME_SCALE, 4)
    out["paper"] = paper_comparison({n: c["seconds_per_object"] for n, c in conf.items()}, out["profile"])
    if "baseline" in conf and "full" in conf:
        base, full = conf["baseline"], conf["full"]
        out["speedup_actions"] = round(base["actions_per_object"] / max(full["actions_per_object"], 1e-9), 3)
        out["speedup_seconds"] = round(base["seconds_per_object"] / max(full["seconds_per_object"], 1e-9), 3)
        out["goals"] = {"full_4x_fewer_actions": out["speedup_actions"] >= 4.0,
                        "full_iou_at_least_baseline": full["mean_iou"] >= base["mean_iou"]}
    if "baseline" in conf and "auto" in conf:  # issue 29: whole tracks pre-labelled
        base, auto = conf["baseline"], conf["auto"]
        out["speedup_actions_auto"] = round(base["actions_per_object"] / max(auto["actions_per_object"], 1e-9), 3)
        out["speedup_seconds_auto"] = round(base["seconds_per_object"] / max(auto["seconds_per_object"], 1e-9), 3)
        out.setdefault("goals", {}).update({
            "auto_4x_fewer_actions": out["speedup_actions_auto"] >= 4.0,
            "auto_4x_fewer_seconds": out["speedup_seconds_auto"] >= 4.0,
            "auto_iou_at_least_baseline": auto["mean_iou"] >= base["mean_iou"]})
    if "guided" in conf and "motion" in conf:
        tracked = conf["guided"]["assists"]["carry"] > 0  # one-frame folders track nothing: no verdict
        out.setdefault("goals", {})["guided_fewer_actions_than_motion"] = (
            conf["guided"]["actions_per_object"] < conf["motion"]["actions_per_object"] if tracked else None)
    return out


def run(args) -> dict:
    names = [n.strip() for n in str(args.configurations).split(",") if n.strip()]
    unknown = [n for n in names if n not in CONFIGURATIONS]
    if not names or unknown:
        raise InputError(f"--configurations {args.configurations!r}: expected some of {', '.join(CONFIGURATIONS)}")
    if not 0.0 < float(args.target) <= 1.0:
        raise InputError(f"--target must be in (0, 1], got {args.target}")
    use = getattr(args, "interpolation", False) and not getattr(args, "no_interpolation", False)
    every = int(getattr(args, "keyframe_every", DEFAULT_KEYFRAME_EVERY)) if use else None
    if every is not None and every < 1:
        raise InputError(f"--keyframe-every must be >= 1, got {every}")
    scenes = load_dataset(args.data)
    records, frame_changes = effort_records(scenes, names, profile=args.profile, seed=int(args.seed),
                                            target=float(args.target), min_points=int(args.min_points),
                                            budget=int(args.budget), keyframe_every=every,
                                            image_click=bool(getattr(args, "image_click", False)))
    out = summarize(records, frame_changes, float(args.target), args.profile, every,
                    image_click=bool(getattr(args, "image_click", False)))
    out.update({"data": str(args.data), "seed": int(args.seed), "min_points": int(args.min_points),
                "budget": int(args.budget)})
    return out
