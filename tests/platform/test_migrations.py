"""The move of "who annotated" from the crowd's Worker to the work's Annotator keeps existing data."""

from __future__ import annotations

import pytest
from django.db import connection
from django.db.migrations.executor import MigrationExecutor

BEFORE = [("tasks", "0002_annotation_tool"), ("workers", "0002_crowd")]


def _migrate(targets):
    executor = MigrationExecutor(connection)
    executor.loader.build_graph()
    executor.migrate(targets)
    return executor.loader.project_state(targets).apps


def _latest():
    executor = MigrationExecutor(connection)
    return [key for key in executor.loader.graph.leaf_nodes() if key[0] in ("tasks", "workers")]


@pytest.mark.django_db(transaction=True)
def test_workers_trust_and_links_move_to_annotators_and_back():
    latest = _latest()
    old = _migrate(BEFORE)
    Project, Scene = old.get_model("tasks", "Project"), old.get_model("tasks", "Scene")
    Task, Assignment = old.get_model("tasks", "AnnotationTask"), old.get_model("tasks", "Assignment")
    ToolSettings, Worker = old.get_model("tasks", "ToolSettings"), old.get_model("workers", "Worker")
    scene = Scene.objects.create(project=Project.objects.create(name="m"), name="s", source="x", layout="json",
                                 source_key="k")
    task = Task.objects.create(scene=scene, frame_start=0, frame_end=1)
    ann = Worker.objects.create(backend="builtin", external_id="ann", display_name="Ann", trust_score=0.9)
    bob = Worker.objects.create(backend="mturk", external_id="B1", trust_score=0.2, blocked=True,
                                blocked_reason="spam")
    a1 = Assignment.objects.create(task=task, worker=ann, token="t1")
    a2 = Assignment.objects.create(task=task, worker=bob, token="t2")
    staff = Assignment.objects.create(task=task, token="t3")
    ToolSettings.objects.create(worker=ann, data={"point_size": 3.0})

    new = _migrate(latest)
    Worker, Assignment = new.get_model("workers", "Worker"), new.get_model("tasks", "Assignment")
    Annotator, ToolSettings = new.get_model("tasks", "Annotator"), new.get_model("tasks", "ToolSettings")
    ann, bob = Worker.objects.get(external_id="ann"), Worker.objects.get(external_id="B1")
    assert Annotator.objects.count() == 2
    a = Annotator.objects.get(pk=ann.annotator_id)
    b = Annotator.objects.get(pk=bob.annotator_id)
    assert (a.label, a.trust, a.blocked) == ("Ann", 0.9, False)
    assert (b.label, b.trust, b.blocked, b.blocked_reason) == ("mturk:B1", 0.2, True, "spam")
    assert Assignment.objects.get(pk=a1.pk).annotator_id == a.pk
    assert Assignment.objects.get(pk=a2.pk).annotator_id == b.pk
    assert Assignment.objects.get(pk=staff.pk).annotator_id is None
    assert ToolSettings.objects.get().annotator_id == a.pk

    back = _migrate(BEFORE)  # and the way back restores the crowd's own columns
    Worker, Assignment = back.get_model("workers", "Worker"), back.get_model("tasks", "Assignment")
    assert Worker.objects.get(external_id="B1").blocked and Worker.objects.get(external_id="ann").trust_score == 0.9
    assert Assignment.objects.get(pk=a1.pk).worker_id == Worker.objects.get(external_id="ann").pk
    assert back.get_model("tasks", "ToolSettings").objects.get().worker_id == Worker.objects.get(external_id="ann").pk
    _migrate(latest)
