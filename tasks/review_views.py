"""Reviewer pages (staff only): a task's workers' boxes overlaid with the consensus, frame by frame;
accept the consensus, fix or add a box, finish the review; project and scene QA reports.

Views stay thin: they read through ``tasks.qa`` / ``tasks.reports`` and write through
``tasks.actions.qa``. Bad input (``InputError``) answers 400 with the reason.
"""

from __future__ import annotations

from django.contrib import messages
from django.contrib.admin.views.decorators import staff_member_required
from django.db.models import Count, Q
from django.http import HttpResponse, HttpResponseBadRequest, JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import reverse
from django.utils.text import slugify
from django.views.decorators.http import require_POST

from sane.errors import InputError
from tasks import qa
from tasks.actions import qa as qa_actions
from tasks.actions.annotation import scene_frame
from tasks.configurations import configuration_name
from tasks.models import AnnotationTask, Annotator, Box, ConsensusBox, Frame, Project, ReferenceBox
from tasks.reports import FORMATS, build_report, to_html_fragment
from tasks.reports import render as render_report
from tasks.review_media import review_images

# one colour per worker on the review canvas (the consensus is drawn white, the reference red)
WORKER_COLOURS = ("#4fb3ff", "#ff8a4f", "#d36bd0", "#e8d44d", "#6be3d6", "#a0a0ff", "#ffb3d9", "#c8a27a")
GEOMETRY = ("x", "y", "z", "length", "width", "height", "yaw")


def _wants_json(request) -> bool:
    return "application/json" in request.headers.get("Accept", "")


def _bad(request, exc: Exception):
    if _wants_json(request):
        return JsonResponse({"error": str(exc)}, status=400)
    return HttpResponseBadRequest(render(request, "review/error.html", {"error": str(exc)}).content)


def _done(request, task: AnnotationTask, message: str, frame: int | None = None, **payload):
    if _wants_json(request):
        return JsonResponse({"ok": True, "message": message, **payload})
    messages.success(request, message)
    url = reverse("review:task", args=[task.pk])
    if frame is not None:
        url += f"?frame={frame}"
    return redirect(url)


def _frame_arg(request, task: AnnotationTask) -> int:
    raw = request.POST.get("frame") or request.GET.get("frame")
    try:
        index = int(raw) if raw not in (None, "") else task.frame_start
    except ValueError:
        raise InputError(f"frame must be a number, not {raw!r}") from None
    if not task.frame_start <= index <= task.frame_end:
        raise InputError(f"frame {index} is outside the task's frames {task.frame_start}-{task.frame_end}")
    return index


# --- pages ----------------------------------------------------------------------------------------


def qa_state(task: AnnotationTask, report, r: qa.Readiness | None = None) -> dict:
    """Where a task stands for the reviewer: submissions in of those wanted, whom QA waits for
    (``tasks.qa.readiness``, the rule QA itself follows), and its QA."""
    r = qa.readiness(task) if r is None else r
    submitted, waiting = len(r.counted), r.waiting_text()
    if report is None:
        state, label = "pending", f"QA pending: {submitted} of {r.wanted} submitted"
        label += " (QA waits for nobody: it is queued)" if r.complete else f"; QA waits for {waiting}"
    elif qa.is_partial(report):
        cov = report.data.get("coverage") or {}
        state = "partial"
        label = f"partial QA on {cov.get('submitted', '?')} of {cov.get('wanted', r.wanted)} submitted"
        label += " (every wanted submission is in now: QA runs again by itself)" if r.complete \
            else f"; QA waits for {waiting}"
    else:
        state, label = "report", "QA report"
    return {"state": state, "label": label, "submitted": submitted, "wanted": r.wanted, "complete": r.complete,
            "waiting_text": waiting,
            "sentence": qa.partial_sentence(int((report.data.get("coverage") or {}).get("submitted") or 0), r)
            if state == "partial" else ""}


@staff_member_required
def index(request):
    """Every task with a submission or a QA report, project by project, with its state."""
    projects = []
    for project in Project.objects.order_by("name"):
        rows = []
        tasks = (AnnotationTask.objects.filter(scene__project=project).select_related("scene")
                 .annotate(submitted=Count("assignments", filter=Q(assignments__status__in=qa.DONE)),
                           reports=Count("qa_reports"))
                 .filter(Q(submitted__gt=0) | Q(reports__gt=0)).order_by("scene__name", "frame_start"))
        for task in tasks:
            report = qa.latest_report(task)
            clusters = (report.data.get("clusters", []) if report else [])
            state = qa_state(task, report)
            rows.append({"task": task, "report": report, "complete": state["complete"],
                         "qa": state, "clusters": len(clusters),
                         "majority": sum(bool(c.get("in_result")) for c in clusters),
                         "accepted": report.boxes.filter(accepted=True).count() if report else 0,
                         "consensus_gold": (report.data.get("consensus_gold") or {}) if report else {}})
        projects.append({"project": project, "rows": rows})
    return render(request, "review/index.html", {"projects": projects})


@staff_member_required
def project_report(request, pk: int):
    project = get_object_or_404(Project, pk=pk)
    scene = None
    if request.GET.get("scene"):
        scene = get_object_or_404(project.scenes, pk=request.GET["scene"])
    report = build_report(project, scene)
    fmt = request.GET.get("format")
    if fmt:
        if fmt not in FORMATS:
            return _bad(request, InputError(f"format must be one of {FORMATS}"))
        body = render_report(report, fmt, request.GET.get("table") or None)
        types = {"html": "text/html; charset=utf-8", "csv": "text/csv; charset=utf-8", "json": "application/json"}
        response = HttpResponse(body, content_type=types[fmt])
        if fmt != "html" or request.GET.get("download"):
            name = slugify(project.name) + (f"-{slugify(scene.name)}" if scene else "")
            response["Content-Disposition"] = f'attachment; filename="qa-{name}.{fmt}"'
        return response
    return render(request, "review/report.html", {"project": project, "scene": scene, "report": report,
                                                  "fragment": to_html_fragment(report),
                                                  "scenes": project.scenes.order_by("name")})


def _worker_rows(report, task: AnnotationTask) -> list[dict]:
    """The workers the review shows: the report's, then the submitted assignments the report does not
    hold (all of them before QA), so a reviewer sees every submission's boxes from the first one on.
    Each has a colour and a short name with its assignment id (``short``, ``assignment``), which tell
    two workers apart in a narrow column whatever their names."""
    data = report.data if report else {}
    infos = dict(data.get("assignments") or {})
    keys = list(data.get("workers", []))
    later = [a for a in qa.qa_assignments(task) if qa.worker_key(a) not in set(keys)]
    for a in later:
        infos[qa.worker_key(a)] = {"assignment": a.pk, "annotator": a.annotator_id, "label": qa.worker_label(a),
                                   "group": qa.group_of(a), "tool_config": a.tool_config}
    keys += [qa.worker_key(a) for a in later]
    trust = dict(Annotator.objects.filter(pk__in=[i["annotator"] for i in infos.values() if i.get("annotator")])
                 .values_list("pk", "trust"))
    out = []
    for n, w in enumerate(keys):
        info = infos.get(w, {})
        label = info.get("label", w)
        out.append({"key": w, "label": label, "short": qa.short_label(label),
                    "assignment": info.get("assignment", int(w) if str(w).isdigit() else w),
                    "colour": WORKER_COLOURS[n % len(WORKER_COLOURS)], "in_report": n < len(keys) - len(later),
                    "group": info.get("group"),
                    "tool_config": configuration_name(info.get("tool_config") or ""),
                    "agreement": (data.get("agreement") or {}).get(w) or {},
                    "gold": (data.get("gold") or {}).get(w) or {}, "time": info.get("time") or {},
                    "trust": trust.get(info.get("annotator")),
                    "tracks": ((data.get("agreement_tracks") or {}).get(w) or {}),
                    "prelabels": (((data.get("prelabels") or {}).get("workers") or {}).get(w) or {})})
    return out


# what the review says of each assignment against the QA rule (tasks.qa.readiness)
QA_ROLE = {"counted": "in", "extra": "in, beside the wanted (staff's own)", "waiting": "QA waits for it",
           "not_waited": "not waited for (staff's own)"}


def _submissions(task: AnnotationTask, r: qa.Readiness) -> list[dict]:
    """The task's assignments as the reviewer sees them before (or besides) a QA report, each with what
    QA makes of it (in, waited for, not waited for)."""
    role = {a.pk: QA_ROLE[name] for name in QA_ROLE for a in getattr(r, name)}
    waited = {a.pk for a in r.waiting}
    rows = task.assignments.select_related("annotator", "user").annotate(
        live=Count("boxes", filter=Q(boxes__deleted=False))).order_by("pk")
    return [{"assignment": a.pk, "label": qa.worker_label(a), "short": qa.short_label(qa.worker_label(a)),
             "who": "staff" if qa.is_staff_own(a) else "crowd", "status": a.get_status_display(),
             "submitted_at": a.submitted_at, "boxes": a.live, "qa": role.get(a.pk, "-"),
             "waited": a.pk in waited}
            for a in rows]


def _cluster_info(report) -> list[dict]:
    return report.data.get("clusters", []) if report else []


@staff_member_required
def task_review(request, pk: int):
    task = get_object_or_404(AnnotationTask.objects.select_related("scene__project"), pk=pk)
    try:
        index = _frame_arg(request, task)
    except InputError as exc:
        return _bad(request, exc)
    report = qa.latest_report(task)
    frames = list(task.scene.frames.filter(index__gte=task.frame_start, index__lte=task.frame_end).order_by("index"))
    frame = next((f for f in frames if f.index == index), None)
    if frame is None:
        return _bad(request, InputError(f"the scene has no frame {index}"))
    gold = set(qa.gold_frames(task))
    ready = qa.readiness(task)
    workers = _worker_rows(report, task)
    labels = {w["key"]: w["label"] for w in workers}
    clusters = _cluster_info(report)
    boxes = []
    independence = ((report.data or {}).get("prelabels") or {}).get("clusters") or [] if report else []
    if report:
        for cb in report.boxes.filter(frame=frame).order_by("cluster"):
            info = clusters[cb.cluster] if 0 <= cb.cluster < len(clusters) else {}
            members = {m["worker"]: m["iou"] for m in info.get("members", [])}
            alone = independence[cb.cluster] if 0 <= cb.cluster < len(independence) else {}
            boxes.append({"row": cb, "in_result": info.get("in_result", False),
                          "weighted": info.get("weighted_agreement"),
                          "shared_only": bool(alone.get("shared_only")),
                          "independent": alone.get("independent_support"),
                          "members": [{"label": labels.get(w["key"], w["key"]), "colour": w["colour"],
                                       "iou": members.get(w["key"])} for w in workers],
                          "geometry": [(f, getattr(cb, f)) for f in GEOMETRY]})
    context = {
        "task": task, "report": report, "frame": frame, "frames": frames, "gold": gold, "workers": workers,
        "boxes": boxes, "ontology": task.scene.project.ontology or [],
        "accepted": report.boxes.filter(accepted=True).count() if report else 0,
        "complete": ready.complete, "review": (report.data.get("review") if report else None),
        "qa": qa_state(task, report, ready),
        "submissions": _submissions(task, ready),
        "prev": index - 1 if index > task.frame_start else None,
        "next": index + 1 if index < task.frame_end else None,
        "data_url": reverse("review:frame_data", args=[task.pk, index]),
        "points_url": reverse("review:frame_points", args=[frame.pk]),
        "consensus_gold": (report.data.get("consensus_gold") or {}) if report else {},
        "motion_frame": scene_frame(task.scene),
    }
    return render(request, "review/task.html", context)


@staff_member_required
def frame_data(request, pk: int, index: int):
    """What the review canvas draws on one frame (JSON)."""
    task = get_object_or_404(AnnotationTask, pk=pk)
    if not task.frame_start <= index <= task.frame_end:
        return JsonResponse({"error": f"frame {index} is outside the task"}, status=404)
    frame = get_object_or_404(Frame, scene_id=task.scene_id, index=index)
    report = qa.latest_report(task)
    clusters = _cluster_info(report)
    data = report.data if report else {}
    membership = {}
    for ci, c in enumerate(clusters):
        for m in c.get("members", []):
            ids = (data.get("box_ids") or {}).get(m["worker"], [])
            if m["index"] < len(ids):
                membership[ids[m["index"]]] = (ci, m["iou"])
    workers = []
    rows = _worker_rows(report, task)
    box_ids = data.get("box_ids") or {}
    stored = [i for w in rows if w["in_report"] for i in box_ids.get(w["key"], [])]
    later = [w["assignment"] for w in rows if not w["in_report"]]
    by_assignment: dict = {}
    for b in Box.objects.filter(Q(pk__in=stored) | Q(assignment_id__in=later, deleted=False),
                                frame=frame).order_by("track_id", "pk"):
        by_assignment.setdefault(str(b.assignment_id), []).append(b)
    for w in rows:
        workers.append({"key": w["key"], "label": w["label"], "short": w["short"], "assignment": w["assignment"],
                        "colour": w["colour"], "in_report": w["in_report"],
                        "agreement_iou": w["agreement"].get("mean_iou"),
                        "boxes": [{"id": b.pk, "box": list(b.as_array()), "class": b.class_name,
                                   "track_id": b.track_id, "cluster": membership.get(b.pk, (None, None))[0],
                                   "iou": membership.get(b.pk, (None, None))[1]}
                                  for b in by_assignment.get(w["key"], [])]})
    consensus = []
    if report:
        for cb in report.boxes.filter(frame=frame).order_by("cluster"):
            info = clusters[cb.cluster] if 0 <= cb.cluster < len(clusters) else {}
            consensus.append({"id": cb.pk, "cluster": cb.cluster, "box": list(cb.as_array()), "class": cb.class_name,
                              "track_id": cb.track_id, "agreement": cb.agreement, "accepted": cb.accepted,
                              "source": cb.source, "in_result": bool(info.get("in_result")),
                              "members": info.get("members", [])})
    reference = []
    if index in set(qa.gold_frames(task)):
        reference = [{"box": list(r.as_array()), "class": r.class_name, "track_id": r.track_id}
                     for r in ReferenceBox.objects.filter(frame=frame)]
    return JsonResponse({"frame": {"id": frame.pk, "index": frame.index, "frame_id": frame.frame_id,
                                   "points_url": reverse("review:frame_points", args=[frame.pk]),
                                   "gold": bool(reference)},
                         "images": review_images(frame),
                         "report": report.pk if report else None,
                         "workers": workers, "consensus": consensus, "reference": reference})


# --- decisions ------------------------------------------------------------------------------------


def _report_or_400(task):
    report = qa.latest_report(task)
    if report is None:
        raise InputError("the task has no QA report yet")
    return report


def _box(pk: int) -> ConsensusBox:
    return get_object_or_404(ConsensusBox.objects.select_related("report__task__scene__project", "frame"), pk=pk)


def _current(box: ConsensusBox) -> None:
    if qa.latest_report(box.report.task).pk != box.report_id:
        raise InputError("this box belongs to an older QA report of the task; reload the page")


@staff_member_required
@require_POST
def accept_all(request, pk: int):
    task = get_object_or_404(AnnotationTask, pk=pk)
    try:
        report = _report_or_400(task)
        raw = request.POST.get("min_agreement")
        threshold = float(raw) if raw not in (None, "") else None
        n = qa_actions.accept_boxes(report, min_agreement=threshold, user=request.user)
    except (InputError, ValueError) as exc:
        return _bad(request, exc)
    return _done(request, task, f"{n} consensus box(es) accepted", request.POST.get("frame") or None, accepted=n)


@staff_member_required
@require_POST
def accept_box(request, pk: int):
    box = _box(pk)
    try:
        _current(box)
    except InputError as exc:
        return _bad(request, exc)
    qa_actions.accept_boxes(box.report, ids=[box.pk], user=request.user)
    return _done(request, box.report.task, f"box {box.pk} accepted", box.frame.index)


@staff_member_required
@require_POST
def reject_box(request, pk: int):
    box = _box(pk)
    try:
        _current(box)
    except InputError as exc:
        return _bad(request, exc)
    qa_actions.reject_box(box, user=request.user)
    return _done(request, box.report.task, f"box {box.pk} not accepted", box.frame.index)


def _geometry(request) -> list:
    missing = [f for f in GEOMETRY if request.POST.get(f) in (None, "")]
    if missing:
        raise InputError(f"missing {', '.join(missing)}")
    try:
        return [float(request.POST[f]) for f in GEOMETRY]
    except ValueError:
        raise InputError("x y z length width height yaw must be numbers") from None


def _track(request):
    raw = request.POST.get("track_id")
    if raw in (None, ""):
        return None
    try:
        return int(raw)
    except ValueError:
        raise InputError(f"track id must be a whole number, not {raw!r}") from None


@staff_member_required
@require_POST
def fix_box(request, pk: int):
    box = _box(pk)
    try:
        _current(box)
        fixed = qa_actions.fix_box(box, _geometry(request), request.POST.get("class_name") or None, _track(request),
                                   user=request.user)
    except InputError as exc:
        return _bad(request, exc)
    return _done(request, box.report.task, f"box {box.pk} fixed", box.frame.index,
                 box={"id": fixed.pk, "box": list(fixed.as_array())})


@staff_member_required
@require_POST
def add_box(request, pk: int):
    task = get_object_or_404(AnnotationTask.objects.select_related("scene__project"), pk=pk)
    try:
        report = _report_or_400(task)
        index = _frame_arg(request, task)
        track = _track(request)
        box = qa_actions.add_box(report, index, _geometry(request), request.POST.get("class_name", ""),
                                 -1 if track is None else track, user=request.user)
    except InputError as exc:
        return _bad(request, exc)
    return _done(request, task, f"box {box.pk} added", index, box={"id": box.pk})


@staff_member_required
@require_POST
def finish(request, pk: int):
    task = get_object_or_404(AnnotationTask, pk=pk)
    try:
        qa_actions.finish_review(task, user=request.user)
    except InputError as exc:
        return _bad(request, exc)
    return _done(request, task, "review finished: the accepted boxes are the task's result")


@staff_member_required
@require_POST
def run_qa(request, pk: int):
    task = get_object_or_404(AnnotationTask, pk=pk)
    out = qa_actions.run_task_qa(task.pk)
    msg = "QA report is current" if out.get("skipped") else "QA report stored"
    return _done(request, task, out.get("reason") or msg, **{k: v for k, v in out.items() if k != "task"})
