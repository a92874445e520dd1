"""Long carries and whole-track edits on stored frames: carry to the end of the task (forward or
backward), keyframe interpolation, and one size per track.

Nothing here is stored: each call answers boxes, and the tool writes them through its sync queue
(versioned, one undo step), as it does for ``track/``. Each request is bounded so that no request
holds a web worker for more than a few seconds:

- a carry moves at most ``SANE_CARRY_MAX_STEPS`` box-frames (boxes x frames) per request (more is
  refused with a 400 before any work; ``max_frames`` asks for fewer frames), and stops reading
  frames after ``SANE_CARRY_MAX_SECONDS`` (the tracks still going then stop with reason ``limit``:
  carry again from there);
- an interpolation fills at most ``SANE_CARRY_MAX_STEPS`` frames;
- a track size reads at most ``SANE_TRACK_SIZE_MAX_BOXES`` frames.
"""

from __future__ import annotations

import time

import numpy as np
from django.conf import settings

from sane.errors import InputError
from sane.tracking import STOP_REASONS, apply_track_size, box_point_counts, carry_to_end, interpolate_boxes, track_size
from tasks.actions.annotation.assignment import (
    assignment_frames,
    frame_in_range,
    require_feature,
    require_tracker,
    tool_trackers,
)
from tasks.actions.annotation.boxes import _record, clean_geometry, clean_track_id
from tasks.actions.annotation.engine import (
    DEFAULT_TRACK_MAX_BOXES,
    _frame_time,
    check_track_size,
    clean_direction,
    clean_track_boxes,
    frame_points,
    frame_pose,
    scene_frame,
    track_history,
    tracking_params,
)
from tasks.actions.annotation.settings import TRACKERS, tool_settings
from tasks.models import Assignment, Box

DEFAULT_CARRY_MAX_STEPS = 1000  # box-frames per request: ~3 ms per guided box step, plus a frame load per frame
DEFAULT_CARRY_MAX_SECONDS = 4.0
DEFAULT_TRACK_SIZE_MAX_BOXES = 100
# why a carried track stopped: the engine's reasons, and two of the platform's
CARRY_REASONS = (*STOP_REASONS, "annotated", "limit")
INTERPOLATION_METHODS = ("motion", "guided")


def carry_limits() -> dict:
    """The bounds of one long request (the settings, or their defaults)."""
    return {
        "carry_max_steps": max(1, int(getattr(settings, "SANE_CARRY_MAX_STEPS", DEFAULT_CARRY_MAX_STEPS))),
        "carry_max_seconds": float(getattr(settings, "SANE_CARRY_MAX_SECONDS", DEFAULT_CARRY_MAX_SECONDS)),
        "track_size_max_boxes": max(1, int(getattr(settings, "SANE_TRACK_SIZE_MAX_BOXES",
                                                   DEFAULT_TRACK_SIZE_MAX_BOXES))),
        "track_max_boxes": int(getattr(settings, "SANE_TRACK_MAX_BOXES", DEFAULT_TRACK_MAX_BOXES)),
    }


def _box_list(array) -> list[float]:
    return [float(v) for v in clean_geometry(array)]


def _obstacles(assignment: Assignment, frame_ids, track_ids) -> dict[int, np.ndarray]:
    """Per frame (its pk), the stored live boxes of the other tracks: the carried boxes stay off them."""
    out: dict[int, list] = {f: [] for f in frame_ids}
    rows = Box.objects.filter(assignment=assignment, deleted=False, frame_id__in=list(frame_ids)) \
        .exclude(track_id__in=list(track_ids))
    for row in rows:
        out[row.frame_id].append(row.as_array())
    return {f: np.array(v).reshape(-1, 7) for f, v in out.items()}


def _method(assignment: Assignment, method: str | None, allowed: tuple) -> str:
    method = method or tool_settings(assignment)["tracker"]
    if method not in allowed:
        raise InputError(f"method must be one of {list(allowed)}, got {method!r}")
    require_tracker(assignment, method)
    return method


def carry_to_task_end(assignment: Assignment, from_index: int, boxes: list[dict], method: str | None = None,
                      direction: str | None = None, max_frames: int | None = None) -> dict:
    """Carry ``boxes`` ([{track_id, box}] of frame ``from_index``) frame by frame to the last frame
    of the task (``direction`` "forward") or to its first ("backward"), each track until it stops.

    A track stops where the engine says (``sane.tracking.carry``: ``left``, ``out_of_range``,
    ``unsure``; ``end`` when the frames ran out), where it meets a frame that already holds a box of
    the same track (``annotated``: the annotator's box is kept, the carry does not go past it), or
    where the request's time ran out (``limit``). The stored boxes of the other tracks on each frame
    are obstacles the carried boxes keep off. ``copy`` copies the boxes unchanged (every
    configuration may); ``motion`` and ``guided`` need their tracker. A scene without poses is
    carried in the sensor frame (``scene_frame``).

    Returns {"from_frame", "direction", "method", "frame" ("world" | "sensor"), "frames": [{"frame",
    "boxes": [{track_id, box}]}]
    (in carry order, only frames that got a box), "tracks": [{"track_id", "carried", "last_frame",
    "stopped_at", "reason", "message"}], "ms"}; nothing is stored.
    """
    check_track_size(boxes, None)
    step = clean_direction(direction)
    method = _method(assignment, method, TRACKERS)
    src = frame_in_range(assignment, from_index)
    track_ids, start = clean_track_boxes(boxes)
    limits = carry_limits()
    task = assignment.task
    last = task.frame_end if step > 0 else task.frame_start
    indices = list(range(src.index + step, last + step, step))
    if max_frames is not None:
        indices = indices[: max(0, int(max_frames))]
    name = "forward" if step > 0 else "backward"
    if not indices:
        raise InputError(f"frame {src.index} is the {'last' if step > 0 else 'first'} frame of this task: "
                         f"there is nothing to carry {name} to")
    m = len(track_ids)
    if m * len(indices) > limits["carry_max_steps"]:
        cap = limits["carry_max_steps"]
        raise InputError(f"carrying {m} boxes over {len(indices)} frames is {m * len(indices)} box-frames, more "
                         f"than the {cap} one request may carry: carry fewer boxes, or at most "
                         f"{max(1, cap // max(m, 1))} frames at a time (max_frames)")
    started = time.perf_counter()
    by_index = {f.index: f for f in assignment_frames(assignment).filter(index__in=indices).select_related("scene")}
    present = []
    for i in indices:  # a scene without a frame of the range ends the carry there
        if i not in by_index:
            break
        present.append(i)
    indices = present
    # where each track meets a box of its own already (the annotator's): the carry stops there
    met: dict[int, int] = {}
    for row in Box.objects.filter(assignment=assignment, deleted=False, track_id__in=track_ids,
                                  frame__index__in=indices).values("track_id", "frame__index"):
        s = indices.index(row["frame__index"])
        met[row["track_id"]] = min(met.get(row["track_id"], len(indices)), s)
    cut = [met.get(t, len(indices)) for t in track_ids]
    carried_boxes = np.full((len(indices), m, 7), np.nan)
    reasons, messages = ["end"] * m, [""] * m
    stop_s = [len(indices)] * m
    visited = 0
    if m and indices and max(cut) > 0:
        if method == "copy":
            visited = max(cut)
            carried_boxes[:visited] = start[None]
        else:
            params = tracking_params(assignment)
            deadline = started + limits["carry_max_seconds"]
            obstacles = _obstacles(assignment, [by_index[i].pk for i in indices], track_ids)
            timed_out = [False]

            def frames():
                for s, i in enumerate(indices[: max(cut)]):
                    if s and time.perf_counter() > deadline:
                        timed_out[0] = True
                        return
                    f = by_index[i]
                    obst = obstacles[f.pk]
                    yield {"points": (lambda f=f: frame_points(f)), "pose": frame_pose(f),
                           "time": _frame_time(f, params.dt), "obstacles": obst if obst.shape[0] else None}

            run = [k for k in range(m) if cut[k] > 0]  # a track with a box on the first frame already stays
            history = track_history(assignment, [track_ids[k] for k in run], src, step, params)
            result = carry_to_end(start[run], frames(), history=history, pose_start=frame_pose(src),
                                  time_start=_frame_time(src, params.dt), params=params, method=method)
            visited = result.frames
            carried_boxes[:visited, run] = result.boxes
            for j, k in enumerate(run):
                reasons[k] = result.reasons[j]
                stop_s[k] = int(result.stopped_at[j])
                if reasons[k] != "end":
                    idx = indices[stop_s[k]]
                    messages[k] = result.messages[j].replace(f"stopped at frame {stop_s[k] + 1} of the carry",
                                                             f"stopped at frame {idx}")
                elif timed_out[0] and visited < max(cut):
                    reasons[k], stop_s[k] = "limit", visited
                    messages[k] = (f"stopped at frame {indices[visited]}: this request's time "
                                   f"({limits['carry_max_seconds']:g} s) ran out; carry again from frame "
                                   f"{indices[visited - 1] if visited else src.index}")
    tracks, per_frame = [], [[] for _ in indices]
    for k, t in enumerate(track_ids):
        if cut[k] < len(indices) and cut[k] <= stop_s[k]:
            stop_s[k], reasons[k] = cut[k], "annotated"
            messages[k] = f"stopped at frame {indices[cut[k]]}: it already has a box of track {t}, which is kept"
        n = 0
        while n < min(stop_s[k], visited) and np.isfinite(carried_boxes[n, k, 0]):
            per_frame[n].append({"track_id": t, "box": _box_list(carried_boxes[n, k])})
            n += 1
        if reasons[k] == "end":
            messages[k] = f"carried to frame {indices[n - 1]}, the {'last' if step > 0 else 'first'} frame" \
                if n else "not carried"
        tracks.append({"track_id": t, "carried": n, "last_frame": indices[n - 1] if n else None,
                       "stopped_at": indices[stop_s[k]] if reasons[k] != "end" and stop_s[k] < len(indices) else None,
                       "reason": reasons[k], "message": messages[k]})
    frames_out = [{"frame": indices[s], "boxes": b} for s, b in enumerate(per_frame) if b]
    ms = round((time.perf_counter() - started) * 1000.0, 2)
    where = scene_frame(src.scene)
    _record(assignment, "carry", src, data={"method": method, "direction": name, "boxes": m, "frames": visited,
                                            "created": sum(t["carried"] for t in tracks), "ms": ms, "frame": where})
    return {"from_frame": src.index, "direction": name, "method": method, "frame": where, "frames": frames_out,
            "tracks": tracks, "ms": ms}


def interpolate_track(assignment: Assignment, from_index: int, to_index: int, track_id, box_a, box_b,
                      method: str | None = None) -> dict:
    """The boxes of track ``track_id`` on the frames strictly between keyframes ``from_index`` and
    ``to_index`` (either order), from its keyframe boxes ``box_a`` (on ``from_index``) and ``box_b``
    (on ``to_index``): the engine's ``interpolate_boxes`` in the world frame (the frames' poses and
    times; the sensor frame when the scene has no poses), ``motion`` the path alone, ``guided``
    refined by the guided search on each frame's points, off the stored boxes of the other tracks
    there. One size for all: the track's, from the keyframe that holds more points (guided) or the
    nearer one (motion).

    Returns {"track_id", "from_frame", "to_frame", "method", "frame" ("world" | "sensor": where the
    path ran), "size", "boxes": [{"frame", "box"}] (by rising frame), "ms"}; nothing is stored (the
    tool creates them marked ``interpolated``, and never over a box the annotator made).
    """
    allowed = tuple(t for t in INTERPOLATION_METHODS if t in tool_trackers(assignment))
    if method is None:
        wanted = tool_settings(assignment)["tracker"]
        method = wanted if wanted in allowed else (allowed[-1] if allowed else "motion")
    if method not in INTERPOLATION_METHODS:
        raise InputError(f"interpolation method must be one of {list(INTERPOLATION_METHODS)}, got {method!r}")
    require_tracker(assignment, method)
    track_id = clean_track_id(track_id)
    fa, fb = frame_in_range(assignment, from_index), frame_in_range(assignment, to_index)
    a, b = clean_geometry(box_a), clean_geometry(box_b)
    if fa.index > fb.index:
        fa, fb, a, b = fb, fa, b, a
    between = fb.index - fa.index - 1
    if between < 1:
        raise InputError("the two keyframes must have at least one frame between them")
    cap = carry_limits()["carry_max_steps"]
    if between > cap:
        raise InputError(f"at most {cap} frames can be filled in one request, got {between}")
    started = time.perf_counter()
    rows = list(assignment_frames(assignment).filter(index__gte=fa.index, index__lte=fb.index).select_related("scene"))
    if len(rows) != between + 2:
        raise InputError(f"frames {fa.index}-{fb.index} are not all in this scene")
    params = tracking_params(assignment)
    poses = [frame_pose(f) for f in rows] if fa.scene.has_poses else None
    times = [_frame_time(f, params.dt) for f in rows]
    inner = rows[1:-1]
    points = keyframe_points = obstacles = None
    if method == "guided":
        points = [(lambda f=f: frame_points(f)) for f in inner]
        keyframe_points = (frame_points(fa), frame_points(fb))
        stored = _obstacles(assignment, [f.pk for f in inner], [track_id])
        obstacles = [stored[f.pk] if stored[f.pk].shape[0] else None for f in inner]
    result = interpolate_boxes(a[None], b[None], poses, times, points, params, keyframe_points=keyframe_points,
                               obstacles=obstacles, refine=method == "guided")
    out = [{"frame": f.index, "box": _box_list(result.boxes[k + 1, 0])} for k, f in enumerate(inner)]
    ms = round((time.perf_counter() - started) * 1000.0, 2)
    _record(assignment, "interpolate", fa, data={"method": method, "track_id": track_id, "to": fb.index,
                                                 "boxes": len(out), "ms": ms, "frame": result.frame})
    return {"track_id": track_id, "from_frame": fa.index, "to_frame": fb.index, "method": method,
            "frame": result.frame, "size": [float(v) for v in result.sizes[0]], "boxes": out, "ms": ms}


def track_size_of(assignment: Assignment, boxes: list[dict], best: int | None = None) -> dict:
    """One size for a rigid track from its best-seen frames: ``boxes`` ([{frame, box}], each frame
    once) are ranked by the stored points inside them (``box_point_counts``), then by range, and
    the size is the median over the ``best`` (default 3) best of them (``sane.tracking.track_size``).

    Returns {"size", "frame", "boxes": [{"frame", "box", "points"}] (each box with that size, its
    bottom kept), "ms"}; nothing is stored. Part of guided tracking (the ``guided`` feature). A size
    needs no pose (it is the same in every frame; each box is ranked in its own sensor frame):
    ``frame`` names the scene's frame (``scene_frame``), as the other track answers do.
    """
    require_feature(assignment, "guided", "The track's size from its best-seen frames (part of guided tracking)")
    cap = carry_limits()["track_size_max_boxes"]
    if not boxes:
        raise InputError("name at least one box of the track")
    if len(boxes) > cap:
        raise InputError(f"at most {cap} boxes can be sized in one request, got {len(boxes)}")
    frames = [frame_in_range(assignment, b.get("frame")) for b in boxes]
    if len({f.index for f in frames}) != len(frames):
        raise InputError("each frame may appear once: a track has one box per frame")
    started = time.perf_counter()
    arr = np.array([clean_geometry(b.get("box")) for b in boxes]).reshape(-1, 7)
    counts = np.array([int(box_point_counts(frame_points(f), arr[k:k + 1])[0]) for k, f in enumerate(frames)])
    size = track_size(arr, counts, best=int(best or 3))
    resized = apply_track_size(arr, size)
    ms = round((time.perf_counter() - started) * 1000.0, 2)
    _record(assignment, "track_size", None, data={"boxes": len(frames), "size": [round(float(v), 3) for v in size],
                                                  "ms": ms})
    return {"size": [float(v) for v in size], "frame": scene_frame(frames[0].scene),
            "boxes": [{"frame": f.index, "box": _box_list(resized[k]), "points": int(counts[k])}
                      for k, f in enumerate(frames)], "ms": ms}
