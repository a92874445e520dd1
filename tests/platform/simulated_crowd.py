"""Helpers of ``test_simulated_annotators.py`` (no tests here): a published synthetic project, one run of
``simulate_annotators`` against the live server with everything the tests check captured as plain data,
and the comparison of the platform's run of the policy with the offline driver's.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from io import StringIO

import numpy as np
from django.core.management import call_command

from tasks.actions.tasks import create_tasks_for_scene
from tasks.effort import action_counts
from tasks.jobs import start_precompute
from tasks.models import AnnotationTask, Annotator, Assignment, Box, Experiment, Project, QAReport, ReferenceBox
from tasks.reports import build_report
from tasks.timing import annotation_time
from tests.platform.fixtures import SYNTHETIC, import_test_scenes
from workers.actions.publishing import publish_project
from workers.management.commands import simulate_annotators as command
from workers.models import Worker
from workers.simulated import HttpClient, Summary, crowd

PROJECT = "simulated-crowd"
FRAMES = 2  # one task over the whole synthetic scene (so the offline driver sees the same frames)
CONFIGURATIONS = ["baseline", "full"]
WORKERS = 3
PROFILE = "skilled"
# Chosen, not typical: with this seed the policy needs more actions per object with baseline (worker 0,
# seed 2) than with full (worker 1, seed 3) on this 2-frame scene (``sane.effort.run`` gives the same);
# over seeds it holds about half the time here (skilled), and the effort benchmark shows full costing
# more actions than baseline on one-frame KITTI folders: the README's effort section says why.
SEED = 2


def published_project(name: str = PROJECT, frames: int = FRAMES, configurations=CONFIGURATIONS) -> Project:
    """A synthetic scene in ``name``, an experiment (baseline, full; one assignment each), one task over
    all frames, its proposals precomputed (the jobs run eagerly) and published on the built-in backend."""
    import_test_scenes(SYNTHETIC, name, frames=frames)
    project = Project.objects.get(name=name)
    Experiment.objects.create(project=project, configurations=list(configurations), assignments_per_configuration=1)
    scene = project.scenes.get()
    create_tasks_for_scene(scene, size=frames)
    start_precompute(scene)
    result = publish_project(project, "builtin")
    assert not result.errors and len(result.published) == 1
    return project


@dataclass
class CrowdRun:
    output: str
    summary: Summary
    assignments: list[dict]
    annotators: list[dict]  # the simulated workers' annotators: {pid, simulated, skilled}
    report: dict
    qa_reports: int
    tasks: int
    references: list[list[float]]  # every reference box of the project (7 numbers)
    bodies: list = field(default_factory=list)  # (method, path, status, content type, body) of every response read


def _idle_cut(a: Assignment) -> float:
    """Seconds the timing's idle rule (tasks.timing.IDLE_AFTER_S) cut from the assignment's event
    gaps: a worker looking over many carried boxes sends no event for a while."""
    from tasks.models import AnnotationEvent
    from tasks.timing import IDLE_AFTER_S

    times = sorted((c or at).timestamp() for c, at in
                   AnnotationEvent.objects.filter(assignment=a).values_list("client_time", "at"))
    gaps = np.diff(times)
    # the jump from the simulated session (PAST_HOURS back) to the server's own real-time records
    # follows the session's closing "hidden" event and counts nothing anyway
    return float(np.sum(np.clip(gaps[gaps < 3600.0] - IDLE_AFTER_S, 0.0, None)))


def _assignment_facts(a: Assignment) -> dict:
    boxes = list(Box.objects.filter(assignment=a, deleted=False).select_related("frame"))
    return {"pk": a.pk, "status": a.status, "configuration": a.tool_config, "annotator": a.annotator_id,
            "actions": action_counts(a), "objects": len(boxes), "sources": Counter(b.source for b in boxes),
            "time": annotation_time(a, boxes), "idle_cut": _idle_cut(a)}


def run_simulation(server: str, monkeypatch) -> CrowdRun:
    """``simulate_annotators`` on ``published_project()`` through ``server``, recording what the workers read."""
    project = published_project()
    clients: list[HttpClient] = []

    def recording(url):
        client = HttpClient(url, record=True)
        clients.append(client)
        return client

    monkeypatch.setattr(crowd, "HttpClient", recording)
    seen: dict = {}
    real = command.simulate

    def spy(*args, **kwargs):
        seen["summary"] = real(*args, **kwargs)
        return seen["summary"]

    monkeypatch.setattr(command, "simulate", spy)
    out = StringIO()
    call_command("simulate_annotators", "--project", PROJECT, "--workers", str(WORKERS), "--profile", PROFILE,
                 "--seed", str(SEED), "--server", server, stdout=out)
    summary = seen["summary"]
    pids = [w.pid for w in summary.workers]
    annotators = [{"pid": w.external_id, "simulated": w.annotator.simulated,
                   "skilled": w.annotator.skilled}
                  for w in Worker.objects.filter(external_id__in=pids).select_related("annotator")]
    return CrowdRun(
        output=out.getvalue(), summary=summary,
        assignments=[_assignment_facts(a) for a in Assignment.objects.filter(task__scene__project=project)
                     .order_by("pk")],
        annotators=annotators, report=json.loads(json.dumps(build_report(project), default=str)),
        qa_reports=QAReport.objects.filter(task__scene__project=project).count(),
        tasks=AnnotationTask.objects.filter(scene__project=project).count(),
        references=[list(r.as_array()) for r in ReferenceBox.objects.filter(frame__scene__project=project)],
        bodies=[b for c in clients for b in c.bodies])


def simulated_annotators() -> int:
    return Annotator.objects.filter(simulated=True).count()


# --- the platform's run of the policy against the offline driver's --------------------------------


def compare_runs(platform: list[dict], offline: list[dict]) -> list[str]:
    """What differs between the platform's and the offline driver's run of one worker and configuration.

    Everything must be equal (objects, assist, failed assists, actions by kind, seconds, IoU with the
    seen box). Box numbers cross JSON exactly (Python writes and reads floats by ``repr``), so no other
    tolerance is needed than float noise of the IoU."""
    problems = []
    off = {(r["frame"], r["track"]): r for r in offline}
    mine = {(r["frame"], r["track"]): r for r in platform}
    if set(off) != set(mine) or len(platform) != len(offline):
        problems.append(f"objects differ: only offline {sorted(set(off) - set(mine))}, "
                        f"only platform {sorted(set(mine) - set(off))}")
    for key in [(r["frame"], r["track"]) for r in platform]:
        if key not in off:
            continue
        p, o = mine[key], off[key]
        for name in ("assist", "failed", "class"):
            if p[name] != o[name]:
                problems.append(f"{key}: {name} {p[name]!r} (platform) != {o[name]!r} (offline)")
        if p["actions"] != o["actions"] or p["kinds"] != o["kinds"]:
            problems.append(f"{key}: actions {p['actions']} {p['kinds']} (platform) != {o['actions']} {o['kinds']}")
        elif abs(p["seconds"] - o["seconds"]) > 1e-6:
            problems.append(f"{key}: seconds {p['seconds']:.6f} (platform) != {o['seconds']:.6f} (offline)")
        if abs(p["iou_seen"] - o["iou_seen"]) > 1e-9:
            problems.append(f"{key}: IoU with the seen box {p['iou_seen']} (platform) != {o['iou_seen']} (offline)")
    return problems
