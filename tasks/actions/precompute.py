"""Precompute: per-frame segmentation and automatic box proposals, then per-scene track linking
and the scene's track proposals (each linked track refined from all its frames, ``sane.autolabel``).

Every step is keyed by (frame or scene, step, model version) in PrecomputeRun: a step that already
ran is skipped, and a step that died half-way left nothing (each writes in one transaction), so a
redelivered job simply runs again. The segmenters and the version are the scene's project's
(``tasks.actions.segmenters``: the geometric default, or the project's active model); after a
promotion ``rerun_unannotated`` recomputes the frames no worker has started on.
"""

from __future__ import annotations

import gzip
import logging
import time

import numpy as np
from celery import chord, current_app
from django.conf import settings
from django.core.exceptions import ImproperlyConfigured
from django.db import IntegrityError, transaction
from django.db.models import F

from sane import proposals
from sane.autolabel import Detections, refine_linked
from sane.oneclick import build_context
from tasks.actions import model_servers, segmenters
from tasks.actions.annotation.contexts import precomputed_segmentation, store_frame_context
from tasks.actions.frames import load_frame_points, save_file
from tasks.actions.sensor import scene_sensor
from tasks.models import AnnotationTask, Assignment, Frame, PrecomputeRun, Project, Proposal, Scene

log = logging.getLogger(__name__)

FRAME_STEP = "frame"
TRACKS_STEP = "tracks"


def scorer_name() -> str:
    """The segmenter that scores proposals (settings.SANE_PROPOSAL_SCORER, else the engine's)."""
    return segmenters.settings_scorer_name()


def min_shown_score(project: Project | None = None) -> float:
    """The score below which the tool hides a proposal; 0 when nothing learned scored them (an
    active model of ``project`` scores them)."""
    if not segmenters.uses_learned_scores(project):
        return 0.0
    raw = getattr(settings, "SANE_PROPOSAL_MIN_SCORE", "")
    try:
        return float(raw) if raw not in ("", None) else proposals.MIN_SHOWN_SCORE
    except ValueError:
        raise ImproperlyConfigured(f"SANE_PROPOSAL_MIN_SCORE must be a number, not {raw!r}") from None


def model_version(project: Project | None = None) -> str:
    """Names the engine pieces that produce the project's proposals (no project: the geometric
    default's; an enabled model server: its own, ``model_servers.server_version``); a new version
    recomputes everything."""
    server = model_servers.enabled_server(project)
    if server is not None:
        return model_servers.server_version(server)
    return segmenters.project_version(project)


def mark_scene(scene_id: int, status: str, message: str = "", progress: float | None = None) -> None:
    fields = {"status": status, "status_message": message}
    if progress is not None:
        fields["progress"] = progress
    Scene.objects.filter(pk=scene_id).update(**fields)


def _update_progress(scene_id: int, version: str) -> None:
    done = PrecomputeRun.objects.filter(scene_id=scene_id, step=FRAME_STEP, model_version=version).count()
    total = Frame.objects.filter(scene_id=scene_id).count() or 1
    # the tracks step is the last tenth of the work
    Scene.objects.filter(pk=scene_id).update(progress=0.9 * done / total, status=Scene.Status.RUNNING)


def _frame_boxes(frame: Frame, version: str, points: np.ndarray):
    """(segmentation class ids, one-click segmenter, boxes, classes, scores, point counts, model name) of
    a frame under ``version``: the platform's proposals, or a model server's boxes (asked first, so a
    failing server leaves nothing written)."""
    project = frame.scene.project
    sensor = scene_sensor(frame.scene)
    if model_servers.is_server_version(version):
        server = model_servers.server_for_version(project, version)
        pred = model_servers.ask_frame(server, frame, points)
        segs = segmenters.project_segmenters(project)  # one-click still fits on the project's segmentation
        ctx = build_context(points, segs.oneclick, sensor=sensor)
        return (ctx.segmentation.class_ids, ctx, pred.boxes, pred.classes, pred.scores, pred.point_counts,
                server.name)
    segs = segmenters.segmenters_for_version(project, version)
    result = proposals.propose_frame(points, segmenter=segs.oneclick, scorer=segs.scorer, sensor=sensor)
    ctx = build_context(points, segmentation=precomputed_segmentation(result.class_ids), sensor=sensor)
    name = result.model_name + (f" scored by {result.scorer_name}" if result.scorer_name else "")
    return result.class_ids, ctx, result.boxes, result.classes, result.scores, result.point_counts, name


def precompute_frame(frame_id: int, version: str) -> dict:
    frame = Frame.objects.select_related("scene__project").get(pk=frame_id)
    if PrecomputeRun.objects.filter(frame=frame, step=FRAME_STEP, model_version=version).exists():
        return {"frame": frame_id, "skipped": True}
    started = time.perf_counter()
    points = load_frame_points(frame)
    class_ids, ctx, boxes, classes, scores, counts, name = _frame_boxes(frame, version, points)
    seg_blob = gzip.compress(np.asarray(class_ids).astype(np.int8).tobytes(), mtime=0)
    seg_name = save_file(f"segmentation/scene-{frame.scene_id}/{frame.index:06d}.seg.gz", seg_blob)
    # the one-click context of the frame, built here once so no click request pays for it
    frame.segmentation_file.name = seg_name
    store_frame_context(frame, ctx)
    try:
        with transaction.atomic():
            Proposal.objects.filter(frame=frame, kind=Proposal.Kind.AUTO, model_version=version).delete()
            Proposal.objects.bulk_create([
                Proposal(frame=frame, kind=Proposal.Kind.AUTO, ordinal=i, class_name=cls, score=float(score),
                         point_count=int(count), model_version=version, model_name=name[:100],
                         **Proposal.geometry_kwargs(box))
                for i, (box, cls, score, count) in enumerate(zip(boxes, classes, scores, counts))
            ])
            Frame.objects.filter(pk=frame.pk).update(segmentation_file=seg_name)
            PrecomputeRun.objects.create(scene_id=frame.scene_id, frame=frame, step=FRAME_STEP, model_version=version,
                                         seconds=time.perf_counter() - started,
                                         info={"proposals": len(boxes), "source": name[:100]})
    except IntegrityError:  # another delivery of the same job finished first: nothing to add
        return {"frame": frame_id, "skipped": True}
    _update_progress(frame.scene_id, version)
    return {"frame": frame_id, "proposals": len(boxes)}


def precompute_tracks(scene_id: int, version: str) -> dict:
    """Link the frames' proposals into tracks and fill gaps with tracked proposals."""
    scene = Scene.objects.get(pk=scene_id)
    if PrecomputeRun.objects.filter(scene=scene, frame=None, step=TRACKS_STEP, model_version=version).exists():
        mark_scene(scene_id, Scene.Status.READY, "", progress=1.0)  # a rerun: everything is there already
        return {"scene": scene_id, "skipped": True}
    started = time.perf_counter()
    frames = list(scene.frames.order_by("index"))
    rows_by_frame = []
    for frame in frames:
        rows_by_frame.append(list(frame.proposals.filter(kind=Proposal.Kind.AUTO, model_version=version)
                                  .order_by("ordinal")))
    boxes = [np.array([r.as_array() for r in rows]).reshape(-1, 7) for rows in rows_by_frame]
    classes = [[r.class_name for r in rows] for rows in rows_by_frame]
    scores = [np.array([r.score for r in rows], dtype=np.float64) for rows in rows_by_frame]
    poses = [f.pose_array() for f in frames] if scene.has_poses else None
    times = [f.timestamp if f.timestamp is not None else 0.1 * f.index for f in frames]
    linked = proposals.link_tracks(boxes, classes, poses=poses, timestamps=times, scores_per_frame=scores)
    # each linked track refined from all its frames: the scene's track proposals (sane.autolabel)
    detections = [Detections(b, c, s, np.array([r.point_count for r in rows], dtype=np.int64))
                  for b, c, s, rows in zip(boxes, classes, scores, rows_by_frame)]
    refined = refine_linked(detections, linked, poses=poses, times=times)
    # gaps are filled only on frames of this version: a rerun that left a worker's frame alone adds nothing there
    done = set(PrecomputeRun.objects.filter(scene=scene, step=FRAME_STEP, model_version=version)
               .values_list("frame_id", flat=True))
    try:
        with transaction.atomic():
            Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACKED, model_version=version).delete()
            for rows, keys in zip(rows_by_frame, linked.track_ids):
                for row, key in zip(rows, keys):
                    row.track_key = int(key)
                Proposal.objects.bulk_update(rows, ["track_key"])
            Proposal.objects.bulk_create([
                Proposal(frame=frames[fi], kind=Proposal.Kind.TRACKED, ordinal=i, track_key=int(key),
                         class_name=cls, score=float(score), model_name="tracker", model_version=version,
                         **Proposal.geometry_kwargs(box))
                for fi, items in enumerate(linked.filled) if frames[fi].pk in done
                for i, (key, box, cls, score) in enumerate(items)
            ])
            Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.TRACK, model_version=version).delete()
            Proposal.objects.bulk_create(_track_rows(frames, refined, done, version))
            PrecomputeRun.objects.create(scene=scene, frame=None, step=TRACKS_STEP, model_version=version,
                                         seconds=time.perf_counter() - started,
                                         info={"tracks": int(linked.n_tracks), "track_proposals": len(refined)})
    except IntegrityError:  # another delivery of the same job finished first: the scene is ready
        mark_scene(scene_id, Scene.Status.READY, "", progress=1.0)
        return {"scene": scene_id, "skipped": True}
    mark_scene(scene_id, Scene.Status.READY, "", progress=1.0)
    return {"scene": scene_id, "tracks": int(linked.n_tracks)}


def _track_rows(frames, refined, done: set, version: str) -> list[Proposal]:
    """The refined tracks' boxes as TRACK proposals, on the frames of this version; ordinal by
    track then frame, the track's confidence as each box's score."""
    per_frame: dict[int, list] = {}
    for tr in refined:
        for k, box in zip(tr.frames, tr.boxes):
            if frames[int(k)].pk in done:
                per_frame.setdefault(int(k), []).append((tr, box))
    return [Proposal(frame=frames[k], kind=Proposal.Kind.TRACK, ordinal=i, track_key=int(tr.track_id),
                     class_name=tr.class_name, score=float(tr.confidence), model_name="autolabel",
                     model_version=version, **Proposal.geometry_kwargs(box))
            for k, items in sorted(per_frame.items()) for i, (tr, box) in enumerate(items)]


def reset_progress(scene: Scene) -> None:
    Scene.objects.filter(pk=scene.pk).update(status=Scene.Status.QUEUED, status_message="", progress=F("progress") * 0)


def launch(scene: Scene, version: str, frame_ids=None):
    """Queue one job per frame (all of the scene's, or ``frame_ids``), then link tracks once they are
    done (a chord), under ``version``. With no broker the jobs run here before it returns. The jobs
    are named, not imported: tasks.jobs imports this module."""
    app = current_app
    if frame_ids is None:
        frame_ids = scene.frames.order_by("index").values_list("pk", flat=True)
    header = [app.signature("tasks.precompute_frame", args=(fid, version), immutable=True) for fid in frame_ids]
    body = app.signature("tasks.precompute_tracks", args=(scene.pk, version))
    if not header:  # nothing per frame left: only the tracks
        return app.signature("tasks.precompute_tracks", args=([], scene.pk, version)).apply_async()
    return chord(header, app=app)(body.on_error(app.signature("tasks.precompute_failed",
                                                              kwargs={"scene_id": scene.pk})))


def started_frames(project: Project):
    """Frame ids a worker has started on: in a task with an assignment in progress, submitted or approved."""
    busy = (Assignment.Status.IN_PROGRESS, Assignment.Status.SUBMITTED, Assignment.Status.APPROVED)
    ids = set()
    for scene_id, start, end in (AnnotationTask.objects.filter(scene__project=project, assignments__status__in=busy)
                                 .values_list("scene_id", "frame_start", "frame_end").distinct()):
        ids.update(Frame.objects.filter(scene_id=scene_id, index__gte=start, index__lte=end)
                   .values_list("pk", flat=True))
    return ids


def rerun_unannotated(project: Project) -> int:
    """Precompute the project's current version on every frame no worker has started on (after a
    promotion), in the scenes that were precomputed or are being; returns how many frames were
    queued. Idempotent: frames that have the version already are not queued again."""
    version = model_version(project)
    started = started_frames(project)
    queued = 0
    for scene in Scene.objects.filter(project=project).exclude(
            status__in=(Scene.Status.IMPORTED, Scene.Status.FAILED)).order_by("pk"):
        done = set(PrecomputeRun.objects.filter(scene=scene, step=FRAME_STEP, model_version=version)
                   .values_list("frame_id", flat=True))
        todo = [fid for fid in scene.frames.order_by("index").values_list("pk", flat=True)
                if fid not in started and fid not in done]
        tracks = PrecomputeRun.objects.filter(scene=scene, frame=None, step=TRACKS_STEP, model_version=version)
        if not todo and (not done or tracks.exists()):
            continue
        reset_progress(scene)
        queued += len(todo)
        if not current_app.conf.task_always_eager:
            launch(scene, version, todo)
            continue
        try:  # no broker: the jobs run here, and an eager job calls no error callback
            launch(scene, version, todo)
        except Exception as exc:  # noqa: BLE001 - shown on the scene; the other scenes still run
            log.exception("precompute rerun of scene %s failed", scene.pk)
            mark_scene(scene.pk, Scene.Status.FAILED, f"{exc.__class__.__name__}: {exc}")
    return queued
