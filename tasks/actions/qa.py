"""QA writes: a task's report (consensus boxes, assignment scores) and the reviewer's decisions.

``run_task_qa`` is keyed by what the report was computed from (``tasks.qa.report_key``): running
it again on the same submissions finds the report and changes nothing. A new report is announced
(``tasks.signals.qa_report_stored``): the crowd moves its workers' trust and applies its policy.
"""

from __future__ import annotations

import logging

import numpy as np
from django.db import IntegrityError, transaction
from django.utils import timezone

from sane.boxes import as_boxes
from sane.errors import InputError
from tasks import qa, signals
from tasks.models import AnnotationTask, Assignment, ConsensusBox, Frame, QAReport

log = logging.getLogger(__name__)


def run_task_qa(task_id: int) -> dict:
    """Compute and store the task's QA report unless the same one exists; returns a summary.

    Run while QA still waits for someone (``tasks.qa.readiness``: a reviewer's "Run QA" on what is in),
    the report is ``partial`` (``tasks.qa.coverage``): the review page shows it, but it writes no
    scores on the assignments, leaves the task's status and is not announced, so no trust moves and no
    pay is decided on part of the crowd. When QA waits for nobody, it runs again (``tasks.qa_jobs``);
    if the submissions are the same, the partial report becomes the task's report then.
    """
    task = AnnotationTask.objects.select_related("scene__project").get(pk=task_id)
    assignments = qa.qa_assignments(task)
    if not assignments:
        return {"task": task_id, "skipped": True, "reason": "no submitted assignment"}
    computed = qa.compute(task, assignments)
    key = computed["key"]
    partial = bool(computed["data"]["coverage"]["partial"])
    existing = QAReport.objects.filter(task=task, key=key).first()
    if existing and not (qa.is_partial(existing) and not partial):
        return {"task": task_id, "report": existing.pk, "skipped": True}
    result, data = computed["result"], computed["data"]
    frames = {f.index: f for f in Frame.objects.filter(scene_id=task.scene_id, index__gte=task.frame_start,
                                                       index__lte=task.frame_end)}
    try:
        with transaction.atomic():
            if existing:  # the same submissions, now the whole task: the report stands, its effects follow
                report = existing
                report.data = {**(report.data or {}), "coverage": data["coverage"]}
                QAReport.objects.filter(pk=report.pk).update(data=report.data)
            else:
                report = QAReport.objects.create(task=task, key=key, data=data)
                ConsensusBox.objects.bulk_create([
                    ConsensusBox(report=report, frame=frames[c.frame], cluster=i, track_id=c.track_id,
                                 class_name=c.class_name, agreement=c.agreement,
                                 source=ConsensusBox.Source.CONSENSUS, accepted=False,
                                 **ConsensusBox.geometry_kwargs(c.box))
                    for i, c in enumerate(result.clusters)
                ])
            if not partial:
                for a in assignments:
                    Assignment.objects.filter(pk=a.pk).update(**qa.scores_of(result, qa.worker_key(a)))
                if task.status in (AnnotationTask.Status.DRAFT, AnnotationTask.Status.PUBLISHED):
                    AnnotationTask.objects.filter(pk=task.pk).update(status=AnnotationTask.Status.COMPLETE)
    except IntegrityError:  # the same report was stored by a concurrent run: nothing to add
        report = QAReport.objects.get(task=task, key=key)
        return {"task": task_id, "report": report.pk, "skipped": True}
    if partial:
        return {"task": task_id, "report": report.pk, "clusters": len(result.clusters),
                "result_boxes": len(result.result_clusters()), "partial": True,
                "reason": qa.partial_sentence(data["coverage"]["submitted"], qa.readiness(task))}
    out = {"task": task_id, "report": report.pk, "clusters": len(result.clusters),
           "result_boxes": len(result.result_clusters())}
    announced = {}
    for _receiver, answer in signals.qa_report_stored.send_robust(sender=QAReport, report=report):
        if isinstance(answer, Exception):  # the report is stored; the receiver's own sweep catches up
            log.error("a receiver of qa_report_stored failed for task %s: %r", task_id, answer,
                      exc_info=(type(answer), answer, answer.__traceback__))
            answer = {"error": f"{answer.__class__.__name__}: {answer}"}
        if isinstance(answer, dict):
            announced.update(answer)
    if announced:
        out["announced"] = announced
    return out


# --- the reviewer's decisions ---------------------------------------------------------------------


def _review_note(report: QAReport, user, what: str) -> None:
    data = dict(report.data)
    log = list(data.get("review_log", []))
    log.append({"at": timezone.now().isoformat(), "by": getattr(user, "username", None), "what": what})
    data["review_log"] = log[-500:]
    QAReport.objects.filter(pk=report.pk).update(data=data)
    report.data = data


def accept_boxes(report: QAReport, ids=None, min_agreement: float | None = None, user=None) -> int:
    """Accept consensus boxes: the given ids, or every box with agreement (a share of workers) above
    ``min_agreement``, or by default the boxes the QA module put in its result (``in_result``: the
    trust-weighted majority)."""
    rows = report.boxes.all()
    if ids is not None:
        rows = rows.filter(pk__in=list(ids))
    elif min_agreement is None:
        clusters = report.data.get("clusters") or []
        rows = rows.filter(cluster__in=[c.get("cluster", i) for i, c in enumerate(clusters) if c.get("in_result")])
    else:
        rows = rows.filter(agreement__gt=min_agreement)
    n = rows.update(accepted=True)
    _review_note(report, user, f"accepted {n} box(es)")
    return n


def reject_box(box: ConsensusBox, user=None) -> None:
    ConsensusBox.objects.filter(pk=box.pk).update(accepted=False)
    _review_note(box.report, user, f"rejected box {box.pk}")


def _clean_geometry(values) -> dict:
    """Seven finite numbers x y z length width height yaw with positive sizes; yaw is wrapped."""
    try:
        v = np.array([float(x) for x in values], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("box must be 7 numbers: x y z length width height yaw") from None
    if v.shape != (7,) or not np.isfinite(v).all():
        raise InputError("box must be 7 finite numbers: x y z length width height yaw")
    if not np.all(v[3:6] > 0):
        raise InputError("box length, width and height must be positive")
    return ConsensusBox.geometry_kwargs(as_boxes(v)[0])


def _clean_class(report: QAReport, class_name: str) -> str:
    ontology = report.task.scene.project.ontology or []
    if not class_name or (ontology and class_name not in ontology):
        raise InputError(f"class {class_name!r} is not in the project's ontology {ontology}")
    return class_name


def fix_box(box: ConsensusBox, geometry, class_name: str | None = None, track_id: int | None = None,
            user=None) -> ConsensusBox:
    """The reviewer's correction of a consensus box: it becomes an accepted reviewer box."""
    fields = _clean_geometry(geometry)
    fields["class_name"] = _clean_class(box.report, class_name or box.class_name)
    fields["track_id"] = box.track_id if track_id is None else int(track_id)
    fields.update(source=ConsensusBox.Source.REVIEWER, accepted=True)
    ConsensusBox.objects.filter(pk=box.pk).update(**fields)
    box.refresh_from_db()
    _review_note(box.report, user, f"fixed box {box.pk}")
    return box


def add_box(report: QAReport, frame_index: int, geometry, class_name: str, track_id: int = -1,
            user=None) -> ConsensusBox:
    """A box every worker missed, drawn by the reviewer."""
    task = report.task
    if not task.frame_start <= int(frame_index) <= task.frame_end:
        raise InputError(f"frame {frame_index} is outside the task's frames {task.frame_start}-{task.frame_end}")
    frame = Frame.objects.get(scene_id=task.scene_id, index=int(frame_index))
    fields = _clean_geometry(geometry)
    last = report.boxes.order_by("-cluster").values_list("cluster", flat=True).first()
    box = ConsensusBox.objects.create(report=report, frame=frame, cluster=(last if last is not None else -1) + 1,
                                      track_id=int(track_id), class_name=_clean_class(report, class_name),
                                      agreement=0.0, source=ConsensusBox.Source.REVIEWER, accepted=True, **fields)
    _review_note(report, user, f"added box {box.pk}")
    return box


def finish_review(task: AnnotationTask, user=None) -> None:
    """The reviewer is done: the accepted boxes are the task's result."""
    report = qa.latest_report(task)
    if report is None:
        raise InputError("the task has no QA report to review")
    data = dict(report.data)
    data["review"] = {"by": getattr(user, "username", None), "at": timezone.now().isoformat(),
                      "accepted": report.boxes.filter(accepted=True).count()}
    QAReport.objects.filter(pk=report.pk).update(data=data)
    AnnotationTask.objects.filter(pk=task.pk).update(status=AnnotationTask.Status.REVIEWED)
