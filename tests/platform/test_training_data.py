"""A project's training data: accepted labels become engine frames, gold and a stable share are held back.

On a synthetic project (``make_reviewed_project``): scenes imported, tasks made, one annotator's boxes
submitted, QA run, the consensus accepted and the review finished, as a reviewer does it. The other
training tests build on the same helper."""

from __future__ import annotations

import numpy as np
import pytest
from django.contrib.auth import get_user_model

from sane.errors import InputError
from tasks.actions.qa import accept_boxes, finish_review, run_task_qa
from tasks.actions.tasks import create_tasks_for_scene
from tasks.actions.training import runs
from tasks.actions.training.data import frame_key, training_frames
from tasks.models import AnnotationTask, Assignment, Box, Frame, Project, QAReport, ReferenceBox, Scene
from tests.platform.fixtures import SYNTHETIC, import_test_scenes, media_dir  # noqa: F401

pytestmark = pytest.mark.django_db

# A network small enough to train in seconds on one CPU core; each test sets its steps.
TINY = {"widths": [4, 8, 8, 8], "batch": 2, "synthetic": 1, "steps": 4, "seeds": [0], "checkpoint_every": 2}


def make_reviewed_project(name: str = "learn", frames: int = 4, per_task: int = 4, shift: float = 0.0,
                          review: bool = True, gold: int | None = None, **fields) -> Project:
    """A synthetic project whose tasks a staff annotator did (the reference boxes, moved ``shift`` metres
    along x) and a reviewer accepted; ``review=False`` leaves them submitted but not reviewed. ``gold``
    fixes every task's gold frame (by default the tasks pick theirs, seeded by database ids, which
    depend on the tests run before)."""
    project = Project.objects.create(name=name, frames_per_task=per_task, assignments_per_task=1,
                                     **{"holdback_share": 0.0, **fields})
    import_test_scenes(SYNTHETIC, name, frames=frames)
    user = get_user_model().objects.create(username=f"annotator-{name}")
    for scene in Scene.objects.filter(project=project):
        for task in create_tasks_for_scene(scene):
            AnnotationTask.objects.filter(pk=task.pk).update(status=AnnotationTask.Status.PUBLISHED)
            if gold is not None:
                AnnotationTask.objects.filter(pk=task.pk).update(gold_frames=[gold])
            a = Assignment.objects.create(task=task, user=user, status=Assignment.Status.SUBMITTED)
            refs = ReferenceBox.objects.filter(frame__scene=scene, frame__index__gte=task.frame_start,
                                               frame__index__lte=task.frame_end).select_related("frame")
            Box.objects.bulk_create([
                Box(assignment=a, frame=r.frame, track_id=r.track_id, class_name=r.class_name,
                    source=Box.Source.MANUAL, **Box.geometry_kwargs(r.as_array() + [shift, 0, 0, 0, 0, 0, 0]))
                for r in refs])
            run_task_qa(task.pk)
            if review:
                accept_boxes(QAReport.objects.get(task=task))
                finish_review(task)
    return project


@pytest.fixture
def project(media_dir):
    return make_reviewed_project()


def test_accepted_frames_train_and_gold_frames_are_held_back(project):
    data = training_frames(project)
    task = AnnotationTask.objects.get(scene__project=project)
    gold = set(task.gold_frames)
    assert gold and data.summary["gold_frames"] == len(gold)
    frames = {f.index: f for f in Frame.objects.filter(scene__project=project).select_related("scene")}
    assert {f.index for f in data.heldback} == gold  # share 0: only the gold frames
    assert {f.index for f in data.train} == set(frames) - gold
    assert data.summary["train"] == sorted(frame_key(frames[f.index]) for f in data.train)
    for f in data.train:  # labelled with the accepted boxes, points from storage, camera 2 kept
        accepted = np.array(sorted(cb.as_array().tolist() for cb in
                                   task.qa_reports.get().boxes.filter(accepted=True, frame__index=f.index)))
        np.testing.assert_allclose(np.array(sorted(f.labels.boxes.tolist())), accepted.reshape(-1, 7))
        assert f.points.shape == (frames[f.index].point_count, 4) and f.calib is not None
    for f in data.heldback:  # a gold frame's labels are its reference boxes
        refs = ReferenceBox.objects.filter(frame=frames[f.index])
        assert len(f.labels) == refs.count() and set(f.labels.classes) == {r.class_name for r in refs}


def test_the_held_back_share_is_stable_as_frames_are_added(media_dir):
    project = make_reviewed_project(frames=8, per_task=2, holdback_share=0.3, gold_share=0.0)
    data = training_frames(project)
    assert data.summary["gold_frames"] == 0 and 0 < len(data.heldback) < 8
    assert set(data.summary["train"]).isdisjoint(data.summary["heldback"])
    again = training_frames(project, selection={"train": data.summary["train"][:-1],
                                                "heldback": data.summary["heldback"]})
    assert again.summary["train"] == data.summary["train"][:-1]  # a run's own selection is kept
    assert again.summary["heldback"] == data.summary["heldback"]


def test_training_is_refused_with_a_reason(media_dir):
    unreviewed = make_reviewed_project("open", review=False)
    with pytest.raises(InputError, match="no accepted labels yet"):
        training_frames(unreviewed)
    with pytest.raises(InputError, match="no accepted labels yet"):
        runs.start_training(unreviewed, TINY)
    no_gold = make_reviewed_project("nogold", gold_share=0.0)
    with pytest.raises(InputError, match="holds no frame back"):
        training_frames(no_gold)


def test_references_train_only_when_the_project_allows_it(media_dir):
    project = make_reviewed_project("refs", frames=4, per_task=2, review=False)
    first = AnnotationTask.objects.filter(scene__project=project).order_by("frame_start").first()
    accept_boxes(QAReport.objects.get(task=first))
    finish_review(first)
    with_refs = training_frames(project)
    without = {f.index for f in with_refs.train + with_refs.heldback}
    assert without <= set(range(first.frame_start, first.frame_end + 1)) | set(
        i for t in AnnotationTask.objects.filter(scene__project=project) for i in t.gold_frames)
    Project.objects.filter(pk=project.pk).update(train_on_references=True)
    project.refresh_from_db()
    data = training_frames(project)
    assert {f.index for f in data.train + data.heldback} == {0, 1, 2, 3}
    assert data.summary["reference_frames"] > 0


def test_settings_are_checked_before_a_run_is_stored(project):
    for bad, message in (({"steps": 0}, "steps"), ({"seeds": []}, "seeds"), ({"widths": [4, 8]}, "widths"),
                         ({"colour": 1}, "unknown"), ({"shared_data": ["/etc"]}, "not under"),
                         ({"checkpoint_every": 0}, "checkpoint_every"), ({"seed": 1, "seeds": [1]}, "not both")):
        with pytest.raises(InputError, match=message):
            runs.start_training(project, bad)
    assert not project.training_runs.exists()
    clean = runs.clean_settings({"steps": 3, "seed": 4})
    assert clean["seeds"] == [4] and clean["steps"] == 3 and "seed" not in clean
