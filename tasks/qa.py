"""Platform QA, read side: a task's submissions and gold boxes as ``sane.qa`` inputs, the report key,
time per object, and the report's data. Everything that writes lives in ``tasks.actions.qa``.

A task's submissions are the live (not deleted) boxes of its submitted assignments on the task's
frames; workers are named by assignment id (a string), so one person's two assignments never mix.
The reference is the ReferenceBox rows of the task's gold frames. Frames are named by their index.

When QA runs by itself (``readiness``, the one rule behind ``is_complete``, ``coverage``, the review's
state, the submit trigger and the sweep): QA waits for the crowd. ``assignments_wanted`` counts the
crowd's submissions (what the task's HIT offers); every crowd assignment still being worked on is
waited for, and so are the wanted ones nobody has taken yet. A staff user's own assignment
(``Assignment.user``, no crowd annotator: a project manager or reviewer annotating for themselves)
never holds QA up and never stands in for a crowd submission: open, QA does not wait for it;
submitted, its boxes are in the QA as one more worker (``STAFF_TRUST``). A task no crowd annotator
has had an assignment of (work done in-house by staff) counts its staff submissions instead.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

from sane.qa import QA_VERSION, Annotation, QAParams, QAResult, aggregate, quality
from sane.qa.prelabels import UNCHANGED_TOL_M, cluster_independence, prelabel_marks, worker_use
from tasks.effort import actions_per_object
from tasks.models import AnnotationTask, Assignment, Box, ConsensusBox, QAReport, ReferenceBox
from tasks.prelabels import shown_prelabels
from tasks.timing import annotation_time

QA_PARAMS = QAParams()
# Staff annotators (no Annotator row) weigh in the consensus as a fairly trusted worker.
STAFF_TRUST = 0.8
DONE = (Assignment.Status.SUBMITTED, Assignment.Status.APPROVED, Assignment.Status.REJECTED)
OPEN = (Assignment.Status.ASSIGNED, Assignment.Status.IN_PROGRESS)


def worker_key(assignment: Assignment) -> str:
    return str(assignment.pk)


def qa_assignments(task: AnnotationTask) -> list[Assignment]:
    """The task's submitted assignments (approved and rejected ones were submitted too)."""
    return list(task.assignments.filter(status__in=DONE).select_related("annotator", "user").order_by("pk"))


def is_staff_own(assignment: Assignment) -> bool:
    """A staff user's own assignment (a user and no crowd annotator): QA never waits for it."""
    return bool(assignment.user_id) and not assignment.annotator_id


@dataclass
class Readiness:
    """Where a task stands for QA (see the module's docstring for the rule).

    ``counted``: submissions that count toward ``wanted``; ``extra``: staff submissions that are in the
    QA but do not count (a crowd task); ``waiting``: open assignments QA waits for; ``not_waited``:
    open staff assignments it does not wait for; ``untaken``: wanted submissions nobody has taken yet.
    """

    wanted: int
    counted: list = field(default_factory=list)
    extra: list = field(default_factory=list)
    waiting: list = field(default_factory=list)
    not_waited: list = field(default_factory=list)

    @property
    def untaken(self) -> int:
        return max(0, self.wanted - len(self.counted) - len(self.waiting))

    @property
    def complete(self) -> bool:
        return len(self.counted) >= self.wanted and not self.waiting

    def waiting_for(self) -> list[dict]:
        """Who QA waits for, as the review lists them (assignment id, name, status)."""
        return [{"assignment": a.pk, "label": worker_label(a), "status": a.get_status_display()} for a in self.waiting]

    def waiting_text(self) -> str:
        """Whom QA waits for in words ("carl #7 (in progress) and 1 more submission (nobody has taken it
        yet)"), or "" when it waits for nobody."""
        parts = [f"{short_label(worker_label(a))} #{a.pk} ({a.get_status_display()})" for a in self.waiting]
        if self.untaken == 1:
            parts.append("1 more submission (nobody has taken it yet)")
        elif self.untaken:
            parts.append(f"{self.untaken} more submissions (nobody has taken them yet)")
        if len(parts) <= 1:
            return "".join(parts)
        return ", ".join(parts[:-1]) + " and " + parts[-1]


def readiness(task: AnnotationTask) -> Readiness:
    """The one rule for when a task's QA runs by itself: ``Readiness.complete``."""
    rows = list(task.assignments.select_related("annotator", "user").order_by("pk"))
    crowd_task = any(not is_staff_own(a) for a in rows)
    out = Readiness(wanted=max(1, task.assignments_wanted))
    for a in rows:
        staff = is_staff_own(a)
        if a.status in DONE:
            (out.extra if staff and crowd_task else out.counted).append(a)
        elif a.status in OPEN:
            (out.not_waited if staff else out.waiting).append(a)
    return out


def is_complete(task: AnnotationTask) -> bool:
    """Every wanted submission is in and QA waits for nobody (``readiness``)."""
    return readiness(task).complete


def coverage(task: AnnotationTask, assignments=None) -> dict:
    """How much of the task a report rests on: counted submissions of those wanted, staff submissions
    beside them, whom QA still waits for, and whether it is ``partial`` (a reviewer ran QA before QA
    waited for nobody)."""
    r = readiness(task)
    if assignments is not None:
        ids = {a.pk for a in assignments}
        r.counted = [a for a in r.counted if a.pk in ids]
        r.extra = [a for a in r.extra if a.pk in ids]
    return {"submitted": len(r.counted), "wanted": r.wanted, "open": len(r.waiting), "partial": not r.complete,
            "staff": len(r.extra), "untaken": r.untaken, "waiting_for": r.waiting_for()}


def partial_sentence(submitted: int, r: Readiness) -> str:
    """The one sentence that says what a partial report is and when QA runs again by itself."""
    head = f"Partial QA on {submitted} of {r.wanted} wanted submissions, so no scores, trust or pay yet: "
    if r.complete:
        return head + "every wanted submission is in now, so QA runs again by itself."
    verb = "is" if len(r.waiting) + r.untaken == 1 else "are"
    return head + f"QA runs again by itself when {r.waiting_text()} {verb} in."


def is_partial(report: QAReport | None) -> bool:
    """A report computed before every wanted assignment was in (reports older than this field are not)."""
    return bool(report is not None and ((report.data or {}).get("coverage") or {}).get("partial"))


def group_of(assignment: Assignment) -> str:
    """Table 1's worker group: skilled (staff, or an annotator marked skilled) or crowd workers."""
    if assignment.annotator_id:
        return "skilled" if assignment.annotator.skilled else "crowd"
    return "skilled" if assignment.user_id else "crowd"


def worker_label(assignment: Assignment) -> str:
    if assignment.annotator_id:
        return str(assignment.annotator)
    if assignment.user_id:
        return assignment.user.get_username()
    return f"assignment {assignment.pk}"


SHORT_LABEL = 12


def short_label(label: str) -> str:
    """A worker's name for a narrow column: without a backend prefix ("builtin:sim-1-w0" is
    "sim-1-w0"), cut in the middle past ``SHORT_LABEL`` characters so both ends stay. The review puts
    the assignment id beside it, which tells two workers apart whatever their names."""
    name = label.rsplit(":", 1)[-1].strip() or label
    if len(name) <= SHORT_LABEL:
        return name
    head = (SHORT_LABEL - 1) // 2
    return f"{name[:head]}…{name[-(SHORT_LABEL - 1 - head):]}"


def person_key(assignment: Assignment) -> str:
    """Who did it, across tasks: the annotator or the staff user."""
    if assignment.annotator_id:
        return f"annotator:{assignment.annotator_id}"
    if assignment.user_id:
        return f"user:{assignment.user_id}"
    return f"assignment:{assignment.pk}"


def trust_of(assignment: Assignment) -> float:
    return float(assignment.annotator.trust) if assignment.annotator_id else STAFF_TRUST


def task_boxes(task: AnnotationTask, assignments) -> dict[str, list[Box]]:
    """Live boxes per worker key, in a fixed order (frame index, track id, id)."""
    rows = (Box.objects.filter(assignment__in=assignments, deleted=False,
                               frame__scene_id=task.scene_id,
                               frame__index__gte=task.frame_start, frame__index__lte=task.frame_end)
            .select_related("frame").order_by("frame__index", "track_id", "pk"))
    out: dict[str, list[Box]] = {worker_key(a): [] for a in assignments}
    for box in rows:
        out[str(box.assignment_id)].append(box)
    return out


def submissions_from(boxes: dict[str, list[Box]]) -> dict[str, list[Annotation]]:
    return {w: [Annotation(b.frame.index, b.track_id, b.class_name, b.as_array()) for b in rows]
            for w, rows in boxes.items()}


def gold_frames(task: AnnotationTask) -> list[int]:
    return sorted(int(i) for i in (task.gold_frames or []) if task.frame_start <= int(i) <= task.frame_end)


def reference_rows(task: AnnotationTask) -> list[ReferenceBox]:
    return list(ReferenceBox.objects.filter(frame__scene_id=task.scene_id, frame__index__in=gold_frames(task))
                .select_related("frame").order_by("frame__index", "pk"))


def reference_from(rows) -> list[Annotation]:
    return [Annotation(r.frame.index, r.track_id, r.class_name, r.as_array()) for r in rows]


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(json.dumps(part, sort_keys=True, separators=(",", ":")).encode())
        h.update(b"\0")
    return h.hexdigest()[:40]


def report_key(task: AnnotationTask, assignments, boxes, refs) -> str:
    """What the report was computed from: the boxes' content (not their timestamps or the
    assignments' statuses, so approving a worker does not make the report stale), the gold boxes,
    the engine version and the thresholds. Trust is left out on purpose: the report's own trust
    update must not make the next run look new."""
    subs = [[worker_key(a), [[b.frame.index, b.track_id, b.class_name, [repr(v) for v in b.as_array()]]
                             for b in boxes[worker_key(a)]]] for a in assignments]
    gold = [[r.frame.index, r.track_id, r.class_name, [repr(v) for v in r.as_array()]] for r in refs]
    digest = _digest(QA_PARAMS.to_dict(), task.frame_start, task.frame_end, subs, gold_frames(task), gold)
    return f"{QA_VERSION}-{digest}"


# --- computing a task's QA ------------------------------------------------------------------------


def compute(task: AnnotationTask, assignments=None) -> dict:
    """Everything a report needs, read from the database and computed with ``sane.qa``.

    Returns {"key", "result" (QAResult), "data" (the report's JSON), "boxes", "assignments"}.
    """
    assignments = qa_assignments(task) if assignments is None else list(assignments)
    boxes = task_boxes(task, assignments)
    refs = reference_rows(task)
    trust = {worker_key(a): trust_of(a) for a in assignments}
    gold = gold_frames(task)
    result = aggregate(submissions_from(boxes), reference_from(refs) if gold else None, trust=trust,
                       gold_frames=gold if gold else None, params=QA_PARAMS)
    data = result.to_dict()
    data["task"] = {"id": task.pk, "scene": task.scene_id, "scene_name": task.scene.name,
                    "project": task.scene.project_id, "frame_start": task.frame_start,
                    "frame_end": task.frame_end}
    data["coverage"] = coverage(task, assignments)
    data["box_ids"] = {w: [b.pk for b in rows] for w, rows in boxes.items()}
    data["reference_ids"] = [r.pk for r in refs]
    info = {}
    for a in assignments:
        w = worker_key(a)
        info[w] = {
            "assignment": a.pk, "annotator": a.annotator_id, "user": a.user_id, "person": person_key(a),
            "label": worker_label(a), "group": group_of(a), "tool_config": a.tool_config,
            "status": a.status, "trust": trust[w],
            "time": annotation_time(a, boxes[w]),
            "actions": actions_per_object(a, boxes[w]),
            "quality": _quality(result, w),
        }
    data["prelabels"] = prelabel_report(task, boxes, result, refs, gold)
    for w, use in data["prelabels"]["workers"].items():
        info[w]["prelabels"] = use
    data["assignments"] = info
    return {"key": report_key(task, assignments, boxes, refs), "result": result, "data": data,
            "boxes": boxes, "assignments": assignments}


def prelabel_report(task: AnnotationTask, boxes, result: QAResult, refs, gold) -> dict:
    """Shared acceptance apart from independent agreement (``sane.qa.prelabels``): per worker the
    share of boxes and tracks taken from a pre-label as it came and the unchecked ones gold caught
    (``unchecked``: any), per cluster its independent support."""
    subs = submissions_from(boxes)
    marks = prelabel_marks(subs, shown_prelabels(task))
    workers = worker_use(subs, marks, reference_from(refs) if gold else None, gold)
    for use in workers.values():
        use["unchecked"] = use["unchecked_errors"] > 0
    clusters = cluster_independence(result.clusters, marks)
    return {"workers": workers, "clusters": clusters,
            "shared_only_clusters": sum(c["shared_only"] for c in clusters),
            "tolerance_m": UNCHANGED_TOL_M}


def _quality(result: QAResult, w: str) -> float | None:
    """Gold quality where the worker had gold objects, else agreement quality."""
    q = quality(result.gold.get(w))
    return quality(result.agreement.get(w)) if q is None else q


def latest_report(task: AnnotationTask) -> QAReport | None:
    return task.qa_reports.order_by("-created_at", "-pk").first()


def task_result(task: AnnotationTask) -> list[ConsensusBox]:
    """The task's accepted labels: accepted boxes of its latest report."""
    report = latest_report(task)
    if report is None:
        return []
    return list(report.boxes.filter(accepted=True).select_related("frame").order_by("frame__index", "track_id", "pk"))


def scores_of(result: QAResult, w: str) -> dict:
    """The three numbers an assignment row carries (None where there is nothing to score)."""
    agree = result.agreement.get(w) or {}
    gold = result.gold.get(w) or {}
    if agree.get("objects"):
        agreement = agree.get("mean_iou")
    else:  # the consensus holds no object: agreeing means having drawn nothing either
        agreement = 0.0 if agree.get("extra_boxes") else 1.0
    return {
        "agreement_iou": agreement,
        "gold_iou": gold.get("mean_iou") if gold.get("objects") else None,
        "gold_recall": gold.get("recall_50") if gold.get("objects") else None,
    }


def reviewed_tasks(scene) -> list[tuple[AnnotationTask, list]]:
    """(task, accepted boxes) of the scene's tasks that have a review result: what the export writes
    and what trains the project's segmenter."""
    out = []
    for task in scene.tasks.order_by("frame_start"):
        if latest_report(task) is None:
            continue
        accepted = task_result(task)
        if accepted or task.status == AnnotationTask.Status.REVIEWED:
            out.append((task, accepted))
    return out
