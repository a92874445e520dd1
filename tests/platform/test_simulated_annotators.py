"""``simulate_annotators``: simulated workers through the start links and the annotation API (issue 14).

One run (``simulated_crowd.run_simulation``: a synthetic scene, an experiment of baseline and full, the
task published on the built-in backend, its proposals precomputed, three simulated workers against the
live server) is made by the first test that needs it and kept as plain data for the others (each
transactional test empties the database after it):

- ``test_simulated_crowd_end_to_end``: every assignment submitted, QA stored, Table 2 rows for both
  configurations from the workers' own action events, baseline needing more actions per object;
- ``test_platform_and_offline_runs_of_the_policy_agree``: the same policy run by ``sane.effort.run`` on
  the same engine scene, seed, profile and configuration does object for object the same;
- ``test_simulated_workers_get_no_reference_boxes``: nothing a worker read holds a reference box, and
  the report marks them simulated.

The other tests make their own: objects appearing and dropping out (compared with the offline driver
too), the errors of a project with nothing open, a start link that refuses one worker.
"""

from __future__ import annotations

import json

import pytest
from django.core.management import CommandError, call_command

from sane.effort.run import effort_records
from sane.synthetic import SyntheticConfig, make_scene
from tasks.models import Assignment, Project
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.simulated_crowd import (
    FRAMES,
    PROFILE,
    PROJECT,
    SEED,
    WORKERS,
    CrowdRun,
    compare_runs,
    published_project,
    run_simulation,
)
from workers.actions.publishing import expire_publication
from workers.models import Publication
from workers.simulated import participant_id, simulate

pytestmark = pytest.mark.django_db(transaction=True)

_RUNS: dict[str, CrowdRun] = {}


@pytest.fixture
def crowd_run(media_dir, live_server, monkeypatch) -> CrowdRun:  # noqa: F811
    if "run" not in _RUNS:
        _RUNS["run"] = run_simulation(live_server.url, monkeypatch)
    return _RUNS["run"]


def _keys(value) -> set:
    """Every key of every object inside a JSON value."""
    if isinstance(value, dict):
        return set(value).union(*(_keys(v) for v in value.values()))
    if isinstance(value, list):
        return set().union(*(_keys(v) for v in value))
    return set()


def _session(run: CrowdRun, configuration: str):
    return next(s for s in run.summary.sessions if s.configuration == configuration)


def test_simulated_crowd_end_to_end(crowd_run):
    run = crowd_run
    # the Latin square: worker 0 gets baseline, worker 1 full, worker 2 finds both slots taken
    assert [len(w.sessions) for w in run.summary.workers] == [1, 1, 0]
    assert [s.configuration for s in run.summary.sessions] == ["baseline", "full"]
    assert "all assignments of this task are taken" in run.summary.workers[2].skipped[0][1]
    assert [a["status"] for a in run.assignments] == ["approved", "approved"]  # submitted, then QA approved
    assert run.qa_reports == run.tasks == 1
    assert "assignments done: 2" in run.output and "actions per object" in run.output

    rows = {r["configuration"]: r for r in run.report["table2"]}
    # a skilled profile's workers count in the skilled group (their annotators are marked skilled)
    assert PROFILE == "skilled"
    assert set(rows) == {"baseline", "full"} and {r["group"] for r in rows.values()} == {"skilled"}
    for a, s in zip(run.assignments, run.summary.sessions):
        # the server counted exactly the action events the worker sent, over the boxes it left
        assert sum(a["actions"].values()) == sum(s.actions.values()) and a["actions"] == dict(s.actions)
        assert a["objects"] == s.objects  # one live box per object annotated
        assert rows[a["configuration"]]["actions_per_object"] == pytest.approx(sum(s.actions.values()) / s.objects)
        # time per object is the modelled time: the simulated session plus at most the program's own run
        # time (the server's real-time records of one-click, tracking and submit; see workers.simulated),
        # less what the idle rule cuts where no event came for a while (checking carried boxes sends none)
        assert a["idle_cut"] < 0.1 * s.seconds
        assert s.seconds - a["idle_cut"] <= a["time"]["seconds"] <= s.seconds + s.wall_seconds
        assert a["time"]["source"] == "events"
    assert rows["baseline"]["actions_per_object"] > rows["full"]["actions_per_object"]
    assert rows["full"]["speedup_actions"] > 1.0

    base, full = (run.assignments[0], run.assignments[1])
    # each configuration used only its own tools (the API enforces them; the policy asked for them)
    assert set(base["sources"]) <= {"manual", "tracked"} and not {"click", "accept"} & set(base["actions"])
    assert {"proposal", "one_click"} <= set(full["sources"]) and {"click", "accept"} <= set(full["actions"])
    assert {r["assist"] for r in _session(run, "full").records} >= {"proposal", "oneclick", "carry"}
    carried = [r for r in _session(run, "baseline").records if r["assist"] == "carry"]
    assert carried and all(r["index"] == 1 for r in carried)  # the → key carried frame 0's boxes to frame 1


def _agrees_with_offline(summary, frames: int, min_points: int = 20) -> list:
    """Each session against ``sane.effort.run`` on the engine scene import_test_scenes imported, with the
    worker's seed (SEED + w), the profile, the session's configuration and the same frames."""
    compared = []
    for worker in summary.workers:
        for session in worker.sessions:
            scene = make_scene(SyntheticConfig(seed=0, n_frames=frames))
            offline, _ = effort_records([scene], [session.configuration], profile=PROFILE, seed=worker.seed,
                                        min_points=min_points)
            assert compare_runs(session.records, offline) == [], session.configuration
            assert sum(r["actions"] for r in session.records) == sum(r["actions"] for r in offline)
            compared.append(session)
    return compared


def test_platform_and_offline_runs_of_the_policy_agree(crowd_run):
    """The offline driver runs the policy on the engine's scene with the engine's assists; the platform's
    workers run it with the API's (one-click, the configuration's tracker, the precomputed proposals)."""
    compared = _agrees_with_offline(crowd_run.summary, FRAMES)
    assert [s.configuration for s in compared] == ["baseline", "full"]
    assert all(s.objects > 20 for s in compared)


def test_objects_that_appear_and_drop_out_agree_too(media_dir, live_server):  # noqa: F811
    """Objects counted at 85 points: one appears on frame 1 (a new box there) and one drops out on frame 2
    (the box carried there is deleted), in both runs. At 85 no object's count differs between the raw
    points and the payload's (synthetic points lie on their box's faces: the payload's 5 mm steps move a
    few across them, so a threshold one of them straddles would score it in one run only)."""
    published_project(frames=3)
    summary = simulate(PROJECT, 2, profile=PROFILE, seed=SEED, server=live_server.url, min_points=85)
    compared = _agrees_with_offline(summary, 3, min_points=85)
    assert len(compared) == 2
    for session in compared:
        assert session.deleted == 1 and session.actions["key"] >= 1
        assert [(r["index"], r["track"]) for r in session.records if r["index"] > 0 and r["assist"] != "carry"]
        a = Assignment.objects.get(pk=session.assignment)
        assert a.boxes.filter(deleted=False).count() == session.objects
        assert a.boxes.filter(deleted=True, source="tracked", frame__index=2).count() == 1


def test_simulated_workers_get_no_reference_boxes(crowd_run):
    run = crowd_run
    paths = [path for _, path, _, _, _ in run.bodies]
    own = {f"/api/assignments/{a['pk']}/" for a in run.assignments}
    # a worker only ever opened start links, its annotation page and its own assignment's API
    assert all(p.startswith(("/crowd/start/", "/annotate/")) or any(p.startswith(o) for o in own) for p in paths)
    numbers = {repr(float(v)) for box in run.references for v in box[:2]}  # reference x, y as JSON writes them
    assert len(numbers) > 40
    texts = 0
    for _, path, _, ctype, body in run.bodies:
        if ctype.startswith("application/octet-stream"):
            continue  # the points payload
        text = body.decode("utf-8")
        texts += 1
        assert not any(n in text for n in numbers), path
        if ctype.startswith("application/json"):
            assert not {k for k in _keys(json.loads(text or "null")) if "reference" in k or "gold" in k}, path
    assert texts > 50
    # marked simulated: every simulated worker's annotator, the workers table and Table 2
    assert len(run.annotators) == WORKERS and all(a["simulated"] and a["skilled"] for a in run.annotators)
    assert run.report["workers"] and all(w["simulated"] for w in run.report["workers"])
    assert all(r["simulated_workers"] == r["workers"] == 1 for r in run.report["table2"])


def test_no_open_builtin_publication_is_a_clear_error(media_dir):  # noqa: F811
    Project.objects.create(name="nothing-published")
    with pytest.raises(CommandError, match="no open built-in publication.*publish_tasks"):
        call_command("simulate_annotators", "--project", "nothing-published", "--workers", "1")
    with pytest.raises(CommandError, match="no project named"):
        call_command("simulate_annotators", "--project", "missing", "--workers", "1")
    project = published_project(frames=1)
    expire_publication(Publication.objects.get(task__scene__project=project))
    with pytest.raises(CommandError, match="no open built-in publication"):
        call_command("simulate_annotators", "--project", PROJECT, "--workers", "2", "--seed", str(SEED))
    assert not Assignment.objects.exists()


def test_a_refused_start_is_skipped_not_fatal(media_dir, live_server):  # noqa: F811
    """A worker whose start link gives nothing (here: the participant id claimed from another browser)
    is skipped with the reason; the others work on."""
    project = published_project(frames=1)
    from workers.actions.enrolment import new_builtin_worker

    new_builtin_worker(participant_id(project, SEED, 0))  # someone else's browser holds worker 0's id
    summary = simulate(PROJECT, 2, profile=PROFILE, seed=SEED, server=live_server.url)
    assert summary.workers[0].skipped and "another browser" in summary.workers[0].skipped[0][1]
    assert [s.configuration for s in summary.workers[1].sessions] == ["baseline"]
    assert Assignment.objects.get().status == "submitted"  # the task waits for its second assignment


def test_the_auto_tool_takes_whole_tracks_with_one_action_each(media_dir, live_server):  # noqa: F811
    """Table 2's auto row from simulated workers on a real server: the worker accepts whole tracks (one
    action for all their frames, boxes of source "track"), and the row counts exactly what the worker did."""
    from tasks.reports import build_report

    project = published_project(name="auto-crowd", frames=3, configurations=["baseline", "auto"])
    summary = simulate("auto-crowd", 2, profile=PROFILE, seed=SEED, server=live_server.url)
    auto = next(s for s in summary.sessions if s.configuration == "auto")
    assert auto.actions["accept_track"] >= 1 and "track" in {r["assist"] for r in auto.records}
    a = Assignment.objects.get(pk=auto.assignment)
    tracked = a.boxes.filter(source="track", deleted=False)
    assert tracked.exists() and len(set(tracked.values_list("frame__index", flat=True))) > 1
    rows = {r["configuration"]: r for r in json.loads(json.dumps(build_report(project), default=str))["table2"]}
    assert set(rows) == {"baseline", "auto"}
    # the server counts exactly the worker's actions, the accepted and rejected tracks among them: one each
    assert rows["auto"]["actions_per_object"] == pytest.approx(sum(auto.actions.values()) / auto.objects)
    assert tracked.count() > auto.actions["accept_track"]  # one action, boxes on several frames
    assert "speedup_actions" in rows["auto"]  # against baseline; how much is the effort benchmark's to say

