"""Experiments: the Latin square over tool configurations is balanced, slots are kept, and the design
carries through task creation, publishing on both crowd backends, the admin and the demo."""

from __future__ import annotations

import uuid
from collections import Counter

import pytest
from django.core.exceptions import ValidationError

from tasks.actions.experiments import (
    apply_to_tasks,
    arrival_index,
    assignments_wanted,
    configuration_for,
    rotation,
    task_position,
)
from tasks.actions.tasks import create_tasks_for_scene
from tasks.configurations import CONFIGURATIONS
from tasks.models import AnnotationTask, Annotator, Assignment, Experiment, Project, Scene
from tests.platform.test_crowd_fixtures import crowd_settings, make_task  # noqa: F401
from workers.actions.enrolment import accept_mturk, start_builtin
from workers.actions.publishing import plan_publication, publish_project
from workers.actions.sync import sync_publication
from workers.backends.base import RemoteAssignment
from workers.models import Publication, Worker

pytestmark = pytest.mark.django_db
THREE = ["baseline", "oneclick", "full"]


def project_with_tasks(n_tasks=3, configurations=THREE, per=2, name="exp") -> tuple[Project, list[AnnotationTask]]:
    project = Project.objects.create(name=name, assignments_per_task=3)
    Experiment.objects.create(project=project, configurations=list(configurations),
                              assignments_per_configuration=per)
    scene = Scene.objects.create(project=project, name=f"{name}-scene", source="test", layout="json",
                                 source_key=uuid.uuid4().hex, frame_count=10 * n_tasks)
    return project, [AnnotationTask.objects.create(scene=scene, frame_start=10 * i, frame_end=10 * i + 9)
                     for i in range(n_tasks)]


def take(task, annotator, status=Assignment.Status.ASSIGNED) -> Assignment:
    return Assignment.objects.create(task=task, annotator=annotator, status=status,
                                     tool_config=configuration_for(task, annotator=annotator))


@pytest.mark.parametrize("order", ["worker by worker", "task by task", "interleaved"])
def test_latin_square_is_balanced(order):
    _, tasks = project_with_tasks()
    workers = [Annotator.objects.create(label=f"w{i}") for i in range(6)]
    if order == "worker by worker":
        visits = [(w, t) for w in workers for t in tasks]
    elif order == "task by task":
        visits = [(w, t) for t in tasks for w in workers]
    else:  # each worker starts on a different task, and they come in turns
        visits = [(w, tasks[(i + r) % 3]) for r in range(3) for i, w in enumerate(workers)]
    for w, t in visits:
        take(t, w)
    for t in tasks:  # each task: each configuration the wanted number of times, by different workers
        rows = list(t.assignments.values_list("tool_config", "annotator_id"))
        assert Counter(c for c, _ in rows) == {c: 2 for c in THREE}
        assert len({a for _, a in rows}) == 6
    for w in workers:  # each worker: each configuration once over the three tasks
        assert Counter(w.assignments.values_list("tool_config", flat=True)) == {c: 1 for c in THREE}


def test_rotation_follows_arrival_and_task_position():
    project, tasks = project_with_tasks(per=2)
    a, b = Annotator.objects.create(label="a"), Annotator.objects.create(label="b")
    assert arrival_index(project, a) == 0
    take(tasks[0], a)
    assert arrival_index(project, a) == 0 and arrival_index(project, b) == 1
    assert [task_position(t) for t in tasks] == [0, 1, 2]
    assert rotation(THREE, 1, 1) == ["full", "baseline", "oneclick"]
    assert configuration_for(tasks[1], annotator=b) == "full"  # (k + j) mod 3 = 2
    assert configuration_for(tasks[2], annotator=a) == "full"


def test_slots_are_respected_and_freed():
    _, (task,) = project_with_tasks(n_tasks=1, per=1)
    people = [Annotator.objects.create(label=f"p{i}") for i in range(3)]
    first = take(task, people[0])
    take(task, people[1])
    take(task, people[2])
    assert sorted(task.assignments.values_list("tool_config", flat=True)) == sorted(THREE)
    # an expired assignment frees its slot: the next worker gets that configuration
    Assignment.objects.filter(pk=first.pk).update(status=Assignment.Status.EXPIRED)
    newcomer = Annotator.objects.create(label="new")
    assert configuration_for(task, annotator=newcomer) == first.tool_config
    # the same worker coming back never repeats a configuration on the task
    assert configuration_for(task, annotator=people[0]) != first.tool_config
    # every slot taken: the rotation's first configuration the worker has not had
    take(task, newcomer)
    late = Annotator.objects.create(label="late")
    assert configuration_for(task, annotator=late) in THREE


def test_staff_users_take_part_and_without_an_experiment_full(django_user_model):
    project, (task,) = project_with_tasks(n_tasks=1, per=1)
    lead = django_user_model.objects.create_user("lead", is_staff=True)
    crowd = Annotator.objects.create(label="c")
    take(task, crowd)
    chosen = configuration_for(task, user=lead)
    assert chosen in THREE and chosen != task.assignments.get().tool_config
    Experiment.objects.filter(project=project).update(active=False)
    assert configuration_for(task, annotator=crowd) == "full"
    Experiment.objects.filter(project=project).delete()
    assert configuration_for(task, user=lead) == "full"


def test_experiment_validates_its_configurations():
    project = Project.objects.create(name="v")
    bad = Experiment(project=project, configurations=["baseline", "teleport"])
    with pytest.raises(ValidationError, match="teleport"):
        bad.full_clean()
    with pytest.raises(ValidationError, match="once"):
        Experiment(project=project, configurations=["full", "full"]).full_clean()
    with pytest.raises(ValidationError):
        Experiment(project=project, configurations=[]).full_clean()
    good = Experiment(project=project, configurations=["FULL", "baseline"], assignments_per_configuration=3)
    good.full_clean()
    assert good.configurations == ["full", "baseline"] and good.assignments_wanted == 6


def test_task_creation_wants_configurations_times_assignments():
    project = Project.objects.create(name="tc", assignments_per_task=3, frames_per_task=5)
    scene = Scene.objects.create(project=project, name="s", source="test", layout="json", source_key="k",
                                 frame_count=10)
    Experiment.objects.create(project=project, configurations=list(CONFIGURATIONS), assignments_per_configuration=2)
    made = create_tasks_for_scene(scene)
    wanted = 2 * len(CONFIGURATIONS)  # every configuration, two assignments each
    assert len(made) == 2 and {t.assignments_wanted for t in made} == {wanted}
    assert assignments_wanted(made[0]) == wanted
    Experiment.objects.filter(project=project).update(active=False)
    assert apply_to_tasks(project) == 2  # draft tasks follow the experiment's change
    assert set(AnnotationTask.objects.values_list("assignments_wanted", flat=True)) == {3}


def test_builtin_publishing_and_start_links_follow_the_design(crowd_settings):
    task = make_task(name="bi")
    Experiment.objects.create(project=task.scene.project, configurations=THREE, assignments_per_configuration=1)
    plan = plan_publication(task.scene.project, "builtin")
    assert [i.max_assignments for i in plan.items] == [3]
    result = publish_project(task.scene.project, "builtin")
    assert not result.errors
    pub = Publication.objects.get(task=task, backend="builtin")
    assert pub.max_assignments == 3
    got = [start_builtin(pub, Worker.objects.create(backend="builtin", external_id=f"p{i}")).tool_config
           for i in range(3)]
    assert sorted(got) == sorted(THREE)


def test_mturk_accept_and_sync_follow_the_design(crowd_settings):
    task = make_task(name="mt")
    Experiment.objects.create(project=task.scene.project, configurations=THREE, assignments_per_configuration=1)
    pub = Publication.objects.create(task=task, backend="mturk", sandbox=True, request_token="sane-tok",
                                     external_id="HIT1", status=Publication.Status.PUBLISHED, reward_cents=50,
                                     max_assignments=3, assignment_duration_s=3600, lifetime_s=86400)
    first = accept_mturk(pub, "A1", "W1", "HIT1", "https://workersandbox.mturk.com")
    second = accept_mturk(pub, "A2", "W2", "HIT1", "https://workersandbox.mturk.com")

    class Remote:  # MTurk knows a third assignment whose page never loaded here
        name, sandbox = "mturk", True

        def assignments(self, hit_id):
            return [RemoteAssignment("A3", "W3", "Submitted")]

    sync_publication(pub, Remote())
    third = Assignment.objects.get(crowd__external_id="A3")
    assert sorted([first.tool_config, second.tool_config, third.tool_config]) == sorted(THREE)


def test_admin_sets_up_the_experiment_and_staff_assignments(admin_client, admin_user):
    project, (task,) = project_with_tasks(n_tasks=1, per=1, name="adm")
    page = admin_client.get(f"/admin/tasks/project/{project.pk}/change/")
    assert page.status_code == 200 and b"Latin square" in page.content
    # a new staff assignment left on "from the project's experiment" gets the Latin square's pick
    take(task, Annotator.objects.create(label="first"))
    expected = configuration_for(task, user=admin_user)
    res = admin_client.post("/admin/tasks/assignment/add/", {
        "task": task.pk, "user": admin_user.pk, "tool_config": "", "status": "assigned", "active_seconds": "0",
        "visited_frames": "[]"})
    assert res.status_code == 302, res.content.decode()[:3000]
    assert Assignment.objects.get(user=admin_user).tool_config == expected
    # a legacy value stays selectable on its own assignment
    old = Assignment.objects.create(task=task, tool_config="all")
    form = admin_client.get(f"/admin/tasks/assignment/{old.pk}/change/").content.decode()
    assert "read as full" in form


def _project_form(project, **inline) -> dict:
    return {"name": project.name, "description": "", "ontology": '["Car", "Van"]', "oneclick_params": "{}",
            "tracking_params": "{}", "default_tracker": "guided", "assignments_per_task": "3",
            "frames_per_task": "10", "gold_share": "0.1", "reward_cents": "50",
            "holdback_share": "0.2", "holdback_seed": "0",
            "experiment-TOTAL_FORMS": "1", "experiment-INITIAL_FORMS": "0", "experiment-MIN_NUM_FORMS": "0",
            "experiment-MAX_NUM_FORMS": "1", **{f"experiment-0-{k}": v for k, v in inline.items()}}


def test_admin_project_form_saves_the_experiment_and_updates_draft_tasks(admin_client):
    project = Project.objects.create(name="form")
    scene = Scene.objects.create(project=project, name="s", source="test", layout="json", source_key="k",
                                 frame_count=10)
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=9, assignments_wanted=3)
    url = f"/admin/tasks/project/{project.pk}/change/"
    bad = admin_client.post(url, _project_form(project, configurations="baseline, teleport",
                                               assignments_per_configuration="2", active="on"))
    assert bad.status_code == 200 and b"teleport" in bad.content and not Experiment.objects.exists()
    res = admin_client.post(url, _project_form(project, configurations="baseline, full",
                                               assignments_per_configuration="2", active="on"))
    assert res.status_code == 302, res.content.decode()[:3000]
    experiment = Experiment.objects.get(project=project)
    assert experiment.configurations == ["baseline", "full"] and experiment.assignments_per_configuration == 2
    task.refresh_from_db()
    assert task.assignments_wanted == 4
    listing = admin_client.get("/admin/tasks/project/").content.decode()
    assert "baseline, full x 2" in listing
