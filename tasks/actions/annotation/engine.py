"""The engine on stored frames: one-click, re-fit, height, tracking to the next frame.

It runs in-process, on each frame's one-click context (``tasks.actions.annotation.contexts``: built
once for all processes, kept in a small LRU cache).
"""

from __future__ import annotations

import time
from dataclasses import fields as dc_fields

import numpy as np
from django.conf import settings

from sane.errors import InputError
from sane.oneclick import OneClickParams, estimate_height, one_click, refit_keep_better
from sane.tracking import (
    SENSOR,
    WORLD,
    Observation,
    TrackingParams,
    apply_track_size,
    track_front,
    track_next_frame,
    track_size,
)
from tasks.actions.annotation.assignment import frame_in_range, require_feature, require_tracker
from tasks.actions.annotation.boxes import _record, clean_geometry, clean_track_id
from tasks.actions.annotation.contexts import _is_cached, frame_context
from tasks.actions.annotation.settings import TRACKERS, tool_settings
from tasks.actions.frames import load_frame_points
from tasks.models import Assignment, Box, Frame, Proposal


def oneclick_params(assignment: Assignment, overrides: dict | None = None):
    """The project's one-click parameters, the annotator's radius, then the request's overrides."""
    data = dict(assignment.task.scene.project.oneclick_params or {})
    data["radius"] = tool_settings(assignment)["oneclick_radius"]
    data.update(overrides or {})
    return OneClickParams.from_dict(data)


def scene_frame(scene) -> str:
    """The frame the scene's tracks are related in across frames: ``"world"`` with an ego pose on
    every frame (``Scene.has_poses``), else ``"sensor"`` (``sane.tracking.egoframe``): tracking,
    carries, interpolation and a track's front then run in the sensor frame, and every answer of
    theirs says so."""
    return WORLD if scene.has_poses else SENSOR


FRAME_NOTES = {
    WORLD: "world frame: every frame has an ego pose, so the ego's own motion is taken out of tracking, "
           "carries and interpolation",
    SENSOR: "sensor frame: no ego poses, so tracking, carries and interpolation work in the sensor frame and "
            "the ego's own motion shows as the objects' motion",
}


def scene_frame_note(scene) -> str:
    """``scene_frame`` in a sentence, for the admin's and the review's scene pages."""
    return FRAME_NOTES[scene_frame(scene)]


def frame_pose(frame: Frame):
    """The frame's pose where its scene has poses on every frame, else None: a scene with some
    frames posed runs wholly in the sensor frame, never half in the world."""
    return frame.pose_array() if frame.scene.has_poses else None


def track_boxes_elsewhere(assignment: Assignment, track_id: int, frame_index: int):
    """((T, 7) boxes, their T frames' poses (None where the scene has no poses, ``frame_pose``)) of
    track ``track_id`` on the assignment's other frames: what a one-click in a sequence learns from
    (no points are read, so it stays fast)."""
    rows = list(Box.objects.filter(assignment=assignment, deleted=False, track_id=track_id)
                .exclude(frame__index=frame_index).select_related("frame__scene"))
    return np.array([r.as_array() for r in rows]).reshape(-1, 7), [frame_pose(r.frame) for r in rows]


def one_click_at(assignment: Assignment, frame_index: int, click, overrides: dict | None = None,
                 track_id=None) -> dict:
    """The engine's one-click on a stored frame: {ok, reason, box, class_name, point_count, ms,
    track_size, track_front, frame}. ``track_id``: the object already has this track (in a sequence):
    the box gets the track's size (its bottom kept) and the track's front (``sane.tracking.track_front``:
    turned by pi when it ran against the track's other boxes, in the world frame, or the sensor frame
    when the scene has no poses); ``track_size`` answers the size, ``track_front`` "turned" or "kept"
    and ``frame`` the frame the headings were compared in ("world" | "sensor"), all None when no
    track is named or the track has no other box (one-click's own box)."""
    require_feature(assignment, "oneclick")
    frame = frame_in_range(assignment, frame_index)
    return oneclick_answer(assignment, frame, lambda ctx, prm: one_click(ctx, click, prm), overrides, track_id)


def oneclick_answer(assignment: Assignment, frame: Frame, run, overrides: dict | None = None, track_id=None,
                    record: dict | None = None) -> dict:
    """One-click's answer around an engine call ``run(ctx, params) -> OneClickResult`` on ``frame``
    (the caller checked the feature and the frame): the track's size when ``track_id`` names one,
    the class kept only when in the ontology, the time, and the ``oneclick`` event (``record`` adds
    to its data). The image click (``tasks.actions.annotation.images``) shares it."""
    track_id = None if track_id is None else clean_track_id(track_id)
    started = time.perf_counter()
    cold = not _is_cached(frame)
    ctx = frame_context(frame)
    result = run(ctx, oneclick_params(assignment, overrides))
    out = result.to_dict()
    out.pop("indices")
    out["point_count"] = int(result.indices.size)
    out["context_cached"] = not cold
    out["track_size"] = None
    out["track_front"] = None
    out["frame"] = None
    if track_id is not None and result.ok and out.get("box") is not None:
        boxes, poses = track_boxes_elsewhere(assignment, track_id, frame.index)
        if boxes.shape[0]:
            size = track_size(boxes)
            box = apply_track_size(np.asarray(out["box"])[None], size)[0]
            # the track's own boxes say which end is the front (a single frame often cannot)
            box, turned = track_front(box, boxes, poses, frame_pose(frame))
            out["box"] = [float(v) for v in clean_geometry(box)]
            out["track_size"] = [float(v) for v in size]
            out["track_front"] = "turned" if turned else "kept"
            out["frame"] = scene_frame(frame.scene)
    out["ms"] = round((time.perf_counter() - started) * 1000.0, 2)
    if out["class_name"] is not None and out["class_name"] not in (assignment.task.scene.project.ontology or []):
        out["class_name"] = None
    _record(assignment, "oneclick", frame, data={"ok": result.ok, "reason": result.reason, "ms": out["ms"],
                                                 "cold": cold, **(record or {})})
    return out


def refit_box(assignment: Assignment, frame_index: int, box, class_name: str | None = None) -> dict:
    """Re-fit a box the annotator moved to the points it holds (footprint, heading and height),
    kept only where it fits the object's points better than the box as it was
    (``sane.oneclick.refit_keep_better``): {box, kept ("refit" | "original"), reason, refit,
    points: {total, original, refit}}. The engine's fit is one-click's assist: it needs the
    ``oneclick`` feature."""
    require_feature(assignment, "oneclick", "Re-fit (the engine's fit, part of one-click)")
    frame = frame_in_range(assignment, frame_index)
    hint = clean_geometry(box)
    ctx = frame_context(frame)
    res = refit_keep_better(ctx.points[:, :3], hint, ctx.ground, class_name=class_name,
                            params=oneclick_params(assignment), visibility=ctx.range_image)
    out = res.to_dict()
    out["box"] = [float(v) for v in clean_geometry(res.box)]  # the re-fit is unchecked: shown, never stored
    return out


def estimate_box_height(assignment: Assignment, frame_index: int, box) -> list[float]:
    """Bottom on the ground, top at the highest point over the footprint; the footprint is kept.
    Like re-fit, part of one-click's assist (the ``oneclick`` feature)."""
    require_feature(assignment, "oneclick", "Height estimation (the engine's fit, part of one-click)")
    frame = frame_in_range(assignment, frame_index)
    b = clean_geometry(box)
    ctx = frame_context(frame)
    return [float(v) for v in clean_geometry(estimate_height(ctx.points[:, :3], b, ctx.ground))]


def tracking_params(assignment: Assignment):
    data = dict(assignment.task.scene.project.tracking_params or {})
    known = {f.name for f in dc_fields(TrackingParams)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"project tracking parameters not known to the engine: {unknown}")
    return TrackingParams(**data)


def _frame_time(frame: Frame, dt: float) -> float:
    return float(frame.timestamp) if frame.timestamp is not None else frame.index * dt


DEFAULT_TRACK_MAX_BOXES = 200
DEFAULT_TRACK_MAX_OBSTACLES = 200


def check_track_size(boxes, obstacles) -> None:
    """One track request carries at most SANE_TRACK_MAX_BOXES boxes past SANE_TRACK_MAX_OBSTACLES
    obstacles (more than any real frame holds): the guided tracker's time grows with both."""
    max_boxes = int(getattr(settings, "SANE_TRACK_MAX_BOXES", DEFAULT_TRACK_MAX_BOXES))
    max_obstacles = int(getattr(settings, "SANE_TRACK_MAX_OBSTACLES", DEFAULT_TRACK_MAX_OBSTACLES))
    n_boxes, n_obstacles = len(boxes or []), len(obstacles or [])
    if n_boxes > max_boxes:
        raise InputError(f"at most {max_boxes} boxes can be carried in one request, got {n_boxes}")
    if n_obstacles > max_obstacles:
        raise InputError(f"at most {max_obstacles} obstacles can be given in one request, got {n_obstacles}")


DIRECTIONS = ("forward", "backward")


def clean_direction(direction) -> int:
    """+1 for "forward" (the default), -1 for "backward"; InputError otherwise."""
    direction = direction or "forward"
    if direction not in DIRECTIONS:
        raise InputError(f"direction must be one of {list(DIRECTIONS)}, got {direction!r}")
    return 1 if direction == "forward" else -1


def track_history(assignment: Assignment, track_ids, src: Frame, step: int, params) -> list[list]:
    """Per track, the annotator's boxes the motion model learns from, in the order a carry from
    ``src`` in direction ``step`` (+1 / -1) would have visited them: forward, the frames before
    ``src`` (up to ``params.max_history``) by rising index; backward, the frames after it by
    falling index (the latest frame first, the one next to ``src`` last)."""
    scene = src.scene
    poses = scene.has_poses  # else the sensor frame: no pose at all, not some (``frame_pose``)
    rows = Box.objects.filter(assignment=assignment, deleted=False, track_id__in=list(track_ids),
                              frame__scene_id=scene.pk).select_related("frame")
    if step > 0:
        rows = rows.filter(frame__index__lt=src.index, frame__index__gte=src.index - params.max_history)
        rows = rows.order_by("frame__index")
    else:
        rows = rows.filter(frame__index__gt=src.index, frame__index__lte=src.index + params.max_history)
        rows = rows.order_by("-frame__index")
    history: dict[int, list] = {t: [] for t in track_ids}
    for row in rows:
        history[row.track_id].append(Observation(row.as_array(), _frame_time(row.frame, params.dt),
                                                 row.frame.pose_array() if poses else None))
    return [history[t] for t in track_ids]


def frame_points(frame: Frame):
    """The frame's points: from the one-click context when it is cached, else loaded."""
    return frame_context(frame).points if _is_cached(frame) else load_frame_points(frame)


def clean_track_boxes(boxes: list[dict]) -> tuple[list[int], np.ndarray]:
    """Track ids (each once) and the (M, 7) boxes of a [{track_id, box}] list."""
    track_ids = [clean_track_id(b.get("track_id")) for b in boxes]
    if len(set(track_ids)) != len(track_ids):
        raise InputError("each track may appear once in the boxes to carry")
    return track_ids, np.array([clean_geometry(b.get("box")) for b in boxes]).reshape(-1, 7)


def track_to_next(assignment: Assignment, from_index: int, boxes: list[dict], method: str | None = None,
                  obstacles=None, direction: str | None = None) -> dict:
    """Carry ``boxes`` ([{track_id, box}] of frame ``from_index``) to the next frame (``direction``
    "forward", the default) or to the previous one ("backward").

    The annotator's other boxes of the same tracks feed the motion model (with the frames' poses,
    so ego motion is not object motion): forward the earlier frames', backward the later frames'
    (``track_history``); a scene without poses is tracked in the sensor frame (``scene_frame``).
    ``obstacles``: boxes already final in the target frame (locked, or edited there): the tracker
    never moves them and keeps the others off them.
    Returns {"to_frame", "direction", "method", "frame" ("world" | "sensor"), "boxes": [{track_id,
    box}], "ms"}; nothing is stored.
    At most SANE_TRACK_MAX_BOXES boxes and SANE_TRACK_MAX_OBSTACLES obstacles: more is refused
    (InputError, a 400) before any work.
    """
    check_track_size(boxes, obstacles)
    step = clean_direction(direction)
    method = method or tool_settings(assignment)["tracker"]
    if method not in TRACKERS:
        raise InputError(f"tracker must be one of {list(TRACKERS)}, got {method!r}")
    require_tracker(assignment, method)
    src = frame_in_range(assignment, from_index)
    dst = frame_in_range(assignment, int(from_index) + step)
    started = time.perf_counter()
    track_ids, prev = clean_track_boxes(boxes)
    obst = np.array([clean_geometry(b) for b in (obstacles or [])]).reshape(-1, 7)
    out = prev.copy()
    if prev.shape[0] and method != "copy":
        params = tracking_params(assignment)
        hist = track_history(assignment, track_ids, src, step, params)
        common = dict(time_prev=_frame_time(src, params.dt), time_next=_frame_time(dst, params.dt))
        pose_prev, pose_next = frame_pose(src), frame_pose(dst)
        # motion reads the points too: a carried box's top rises to its roof points (never copy)
        out = track_next_frame(prev, hist, frame_points(dst), pose_prev, pose_next, params, method=method,
                               obstacles=obst if obst.shape[0] else None, **common)
    result = [{"track_id": t, "box": [float(v) for v in clean_geometry(b)]} for t, b in zip(track_ids, out)]
    ms = round((time.perf_counter() - started) * 1000.0, 2)
    name = "forward" if step > 0 else "backward"
    where = scene_frame(src.scene)
    _record(assignment, "track", dst, data={"method": method, "boxes": len(result), "ms": ms, "from": src.index,
                                            "direction": name, "frame": where})
    return {"to_frame": dst.index, "direction": name, "method": method, "frame": where, "boxes": result, "ms": ms}


def frame_proposals(assignment: Assignment, frame_index: int) -> list[dict]:
    """The frame's precomputed proposals (automatic and tracked) of the newest model version."""
    require_feature(assignment, "proposals")
    frame = frame_in_range(assignment, frame_index)
    version = frame.proposals.order_by("-id").values_list("model_version", flat=True).first()
    if version is None:
        return []
    ontology = set(assignment.task.scene.project.ontology or [])
    # the scene's track proposals (Proposal.Kind.TRACK) are not per-frame proposals: no tool shows them yet
    rows = (frame.proposals.filter(model_version=version).exclude(kind=Proposal.Kind.TRACK)
            .order_by("kind", "ordinal"))
    return [{"id": p.pk, "kind": p.kind, "class_name": p.class_name if p.class_name in ontology else None,
             "score": float(p.score), "point_count": p.point_count, "track_key": p.track_key,
             "source": p.model_name, "box": [float(v) for v in p.as_array()]} for p in rows]
