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


@pytest.mark.django_db(transaction=True)
def test_boxes_made_before_interpolation_are_not_interpolated():
    latest = _latest()
    old = _migrate([("tasks", "0006_experiments_simulated")])
    Project, Scene, Frame = (old.get_model("tasks", n) for n in ("Project", "Scene", "Frame"))
    Task, Assignment, Box = (old.get_model("tasks", n) for n in ("AnnotationTask", "Assignment", "Box"))
    scene = Scene.objects.create(project=Project.objects.create(name="m"), name="s", source="x", layout="json",
                                 source_key="k")
    frame = Frame.objects.create(scene=scene, index=0, frame_id="0", point_file="p.bin", point_count=1)
    assignment = Assignment.objects.create(task=Task.objects.create(scene=scene, frame_start=0, frame_end=0),
                                           token="t1")
    row = Box.objects.create(assignment=assignment, frame=frame, track_id=0, class_name="Car", source="tracked",
                             x=1, y=2, z=3, length=4, width=2, height=1.5, yaw=0)
    new = _migrate(latest)
    assert new.get_model("tasks", "Box").objects.get(pk=row.pk).interpolated is False
    new.get_model("tasks", "Box").objects.filter(pk=row.pk).update(interpolated=True)
    back = _migrate([("tasks", "0006_experiments_simulated")])  # and back: the column goes, the box stays
    assert back.get_model("tasks", "Box").objects.get(pk=row.pk).track_id == 0
    _migrate(latest)


@pytest.mark.django_db(transaction=True)
def test_scenes_imported_before_sensor_profiles_have_none():
    latest = _latest()
    old = _migrate([("tasks", "0012_project_override_help")])
    Project, Scene = old.get_model("tasks", "Project"), old.get_model("tasks", "Scene")
    row = Scene.objects.create(project=Project.objects.create(name="m"), name="s", source="x", layout="json",
                               source_key="k")
    new = _migrate(latest)
    assert new.get_model("tasks", "Scene").objects.get(pk=row.pk).sensor_profile is None  # measure_sensors fills it
    new.get_model("tasks", "Scene").objects.filter(pk=row.pk).update(sensor_profile={"version": 1, "beams": 64})
    back = _migrate([("tasks", "0012_project_override_help")])  # and back: the column goes, the scene stays
    assert back.get_model("tasks", "Scene").objects.get(pk=row.pk).name == "s"
    _migrate(latest)
