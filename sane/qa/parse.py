"""Submissions arrive in several shapes (tuples from scripts, dicts from the platform's JSON,
``Annotation`` objects); they are checked and normalised once here, so the QA steps after it
only ever see one shape and every error names the worker and item at fault."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sane.boxes import as_boxes
from sane.errors import InputError
from sane.qa.records import DEFAULT_TRUST, Annotation, jsonable, sort_key


def annotations(items, name: str) -> list[Annotation]:
    """``items`` as Annotations; each item is an Annotation, a dict with frame/track_id/class/box
    or a (frame, track_id, class, box) tuple."""
    out = []
    for n, item in enumerate(items or ()):
        if isinstance(item, Annotation):
            frame, tid, cls, box = item.frame, item.track_id, item.class_name, item.box
        elif isinstance(item, Mapping):
            try:
                frame, box = item["frame"], item["box"]
            except KeyError as exc:
                raise InputError(f"{name} item {n} lacks {exc.args[0]!r}") from None
            tid, cls = item.get("track_id", -1), item.get("class", item.get("class_name", ""))
        else:
            try:
                frame, tid, cls, box = item
            except (TypeError, ValueError):
                raise InputError(f"{name} item {n} must be (frame, track_id, class, box)") from None
        box = as_boxes(box, name=f"{name} item {n} box")
        if box.shape[0] != 1:
            raise InputError(f"{name} item {n}: box must be 7 numbers")
        out.append(Annotation(jsonable(frame), int(-1 if tid is None else tid), str(cls), box[0]))
    return out


def by_frame(anns: Sequence[Annotation]) -> dict:
    """{frame: [index into anns, ...]}."""
    out: dict = {}
    for i, a in enumerate(anns):
        out.setdefault(a.frame, []).append(i)
    return out


def indexed(anns: list[Annotation]) -> dict:
    """One worker's boxes as the QA steps read them: ``"items"`` (every Annotation) and, per
    frame, the indices of that frame's items."""
    return {"items": anns, **by_frame(anns)}


def submissions(subs, trust: Mapping | None):
    """(workers, trust per worker, indexed boxes per worker, sorted frames) of one task's
    submissions: {worker: items} or a list (workers named "0", "1", ...)."""
    if isinstance(subs, Mapping):
        named = [(str(k), v) for k, v in subs.items()]
    else:
        named = [(str(k), v) for k, v in enumerate(subs)]
    workers = [w for w, _ in named]
    if len(set(workers)) != len(workers):
        raise InputError("worker names must be unique")
    if not workers:
        raise InputError("aggregate needs at least one worker's submission")
    trust_map = {}
    for w in workers:
        t = float((trust or {}).get(w, DEFAULT_TRUST))
        if not np.isfinite(t) or t < 0:
            raise InputError(f"trust of worker {w} must be a finite number >= 0")
        trust_map[w] = t
    anns = {}
    frames = set()
    for w, items in named:
        parsed = annotations(items, f"worker {w}")
        d = by_frame(parsed)
        for f, idx in d.items():
            if len({parsed[i].track_id for i in idx if parsed[i].track_id >= 0}) < \
                    sum(parsed[i].track_id >= 0 for i in idx):
                raise InputError(f"worker {w} has two boxes of one track on frame {f!r}")
        frames.update(d)
        anns[w] = {"items": parsed, **d}
    return workers, trust_map, anns, sorted(frames, key=sort_key)
