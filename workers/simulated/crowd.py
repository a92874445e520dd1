"""N simulated workers on a project's open built-in publications, one after the other, and what they did.

Worker w (0 .. N-1) is participant ``sim-<project id>-s<seed>-w<w>``, one browser (its own cookie
jar and HTTP client), with the seed ``seed + w`` for its eyes and hands. It takes the publications in
task order; a start link that gives it nothing (the task's slots are taken, a limit is reached, the
task is no longer offered) is noted and skipped. Its annotator is marked simulated as soon as the
crowd has made it (bookkeeping through ``tasks.actions.annotators.set_simulated``, not behaviour).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import timedelta

from django.db.models import Q
from django.utils import timezone

from sane.effort.policy import DEFAULT_BUDGET, DEFAULT_TARGET
from sane.effort.profiles import get_profile
from tasks.actions.annotators import set_simulated
from tasks.models import Project
from workers import conf
from workers.models import Publication, Worker
from workers.simulated.browser import NotStarted, start
from workers.simulated.client import HttpClient, SimulationError
from workers.simulated.eyes import MIN_POINTS
from workers.simulated.session import Session, SessionResult
from workers.simulated.tool import SimClock

PAST_HOURS = 48.0  # each worker's clock starts this long before now (workers.simulated: the clock)


def participant_id(project: Project, seed: int, w: int) -> str:
    return f"sim-{project.pk}-s{int(seed)}-w{int(w)}"


@dataclass
class WorkerRun:
    pid: str
    seed: int
    annotator: int | None = None
    sessions: list[SessionResult] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)  # (task id, why)
    clamped: bool = False  # the clock reached the present: the server clamped client times


@dataclass
class Summary:
    project: str
    profile: str
    seed: int
    server: str
    workers: list[WorkerRun] = field(default_factory=list)

    @property
    def sessions(self) -> list[SessionResult]:
        return [s for w in self.workers for s in w.sessions]

    @staticmethod
    def figures(sessions) -> dict:
        objects = sum(s.objects for s in sessions)
        actions = sum(sum(s.actions.values()) for s in sessions)
        policy_actions = sum(r["actions"] for s in sessions for r in s.records)
        secs = sum(s.policy_seconds for s in sessions)
        return {"assignments": len(sessions), "objects": objects,
                "actions_per_object": actions / objects if objects else None,
                "policy_actions_per_object": policy_actions / objects if objects else None,
                "seconds_per_object": secs / objects if objects else None,
                "session_seconds_per_object": sum(s.seconds for s in sessions) / objects if objects else None}

    def by_configuration(self) -> dict[str, dict]:
        names = sorted({s.configuration for s in self.sessions})
        return {n: self.figures([s for s in self.sessions if s.configuration == n]) for n in names}

    def lines(self) -> list[str]:
        def num(v, fmt):
            return "-" if v is None else format(v, fmt)

        out = [f"simulated {len(self.workers)} worker(s) ({self.profile}, seed {self.seed}) on project "
               f"{self.project!r} through {self.server}"]
        for w in self.workers:
            for s in w.sessions:
                f = self.figures([s])
                out.append(f"  {w.pid}: assignment {s.assignment} ({s.configuration}): {s.objects} objects, "
                           f"{num(f['actions_per_object'], '.2f')} actions/object, "
                           f"{num(f['seconds_per_object'], '.1f')} s/object, {s.answer.get('status', '?')}")
            for task, why in w.skipped:
                out.append(f"  {w.pid}: task {task} skipped: {why}")
            if w.clamped:
                out.append(f"  {w.pid}: warning: its clock reached the present; times were clamped by the server")
        f = self.figures(self.sessions)
        out.append(f"assignments done: {f['assignments']}, objects: {f['objects']}, actions per object: "
                   f"{num(f['actions_per_object'], '.2f')} (action events; the policy's own count "
                   f"{num(f['policy_actions_per_object'], '.2f')}), modelled seconds per object: "
                   f"{num(f['seconds_per_object'], '.1f')} ({num(f['session_seconds_per_object'], '.1f')} with "
                   f"frame changes)")
        for name, g in self.by_configuration().items():
            out.append(f"  {name}: {g['assignments']} assignment(s), {g['objects']} objects, "
                       f"{num(g['actions_per_object'], '.2f')} actions/object, "
                       f"{num(g['seconds_per_object'], '.1f')} s/object")
        return out


def open_publications(project: Project) -> list[Publication]:
    now = timezone.now()
    return list(Publication.objects.filter(task__scene__project=project, backend="builtin",
                                           status=Publication.Status.PUBLISHED)
                .filter(Q(expires_at__isnull=True) | Q(expires_at__gt=now)).order_by("task_id", "pk"))


def _mark_simulated(run: WorkerRun, skilled: bool) -> None:
    """Once the crowd has made the worker (its first start, whatever it answered): its annotator is
    simulated, in the skilled group when its profile is."""
    if run.annotator is None:
        worker = Worker.objects.filter(backend="builtin", external_id=run.pid).first()
        if worker is not None:
            run.annotator = worker.annotator_id
            set_simulated([run.annotator], skilled=skilled)


def simulate(project: str, workers: int, profile: str = "skilled", seed: int = 0, server: str | None = None,
             target: float = DEFAULT_TARGET, budget: int = DEFAULT_BUDGET, min_points: int = MIN_POINTS,
             client_factory: Callable[[str], HttpClient] | None = None, past_hours: float = PAST_HOURS,
             progress: Callable[[str], None] | None = None) -> Summary:
    """Run ``workers`` simulated workers on ``project``'s open built-in publications; SimulationError
    when there is nothing to work on. ``client_factory(server)`` makes each worker's HTTP client
    (default ``HttpClient``, looked up at call time)."""
    prof = get_profile(profile)
    if int(workers) < 1:
        raise SimulationError("--workers must be at least 1")
    if not 0.0 < float(target) <= 1.0:
        raise SimulationError(f"--target must be in (0, 1], got {target}")
    if int(budget) < 1:
        raise SimulationError("--budget must be at least 1")
    if int(min_points) < 1:
        raise SimulationError("--min-points must be at least 1")
    proj = Project.objects.filter(name=project).first()
    if proj is None:
        raise SimulationError(f"no project named {project!r}")
    pubs = open_publications(proj)
    if not pubs:
        raise SimulationError(f"project {project!r} has no open built-in publication: publish its tasks first "
                              f"(python manage.py publish_tasks --project {project!r} --backend builtin)")
    server = (server or conf.site_url()).rstrip("/")
    summary = Summary(proj.name, prof.name, int(seed), server)
    for w in range(int(workers)):
        run = WorkerRun(participant_id(proj, seed, w), int(seed) + w)
        summary.workers.append(run)
        client = (client_factory or HttpClient)(server)
        clock = SimClock(timezone.now() - timedelta(hours=past_hours))
        for pub in pubs:
            try:
                try:
                    started = start(client, pub.start_url, run.pid)
                finally:
                    _mark_simulated(run, skilled=prof.name == "skilled")
                session = Session(client, started, seed=run.seed, profile=prof, clock=clock, target=target,
                                  budget=budget, min_points=min_points)
                result = session.run()
            except NotStarted as exc:
                run.skipped.append((pub.task_id, str(exc)))
                continue
            run.sessions.append(result)
            run.clamped = run.clamped or clock.now() > timezone.now()
            if progress is not None:
                progress(f"{run.pid}: assignment {result.assignment} ({result.configuration}) submitted, "
                         f"{result.objects} objects")
    return summary
