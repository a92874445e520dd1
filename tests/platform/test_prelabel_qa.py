"""QA that pre-labels do not fool: shared acceptance apart from independent agreement, decoys on gold frames."""

from __future__ import annotations

import numpy as np
import pytest
from django.core.management import call_command

from sane.iou import bev_iou_matrix
from tasks.actions import precompute
from tasks.actions.annotation import FeatureDisabled, create_box, track_proposals
from tasks.jobs import start_precompute
from tasks.models import Assignment, ReferenceBox, Scene
from tasks.prelabels import shown_prelabels, task_tracks
from tasks.qa import compute
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import make_assignment

GOLD = 1


@pytest.fixture
def scene(media_dir):  # noqa: F811
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", "4", verbosity=0)
    scene = Scene.objects.get()
    start_precompute(scene)
    return scene


def accept(assignment, track, track_id, nudge=0.0):
    """A worker accepts a whole track: its boxes on all its frames (``nudge`` m moved along x: edited)."""
    for f in track["frames"]:
        box = list(f["box"])
        box[0] += nudge
        create_box(assignment, frame=f["frame"], box=box, class_name=track["class_name"] or "Car",
                   source="track", track_id=track_id)


def submit(*assignments):
    for a in assignments:
        Assignment.objects.filter(pk=a.pk).update(status=Assignment.Status.SUBMITTED)


@pytest.mark.django_db
def test_two_workers_accepting_the_same_track_untouched_are_one_vote(scene):
    a = make_assignment(scene, end=3, worker="w1", tool_config="auto")
    b = make_assignment(scene, end=3, worker="w2", tool_config="auto")
    c = make_assignment(scene, end=3, worker="w3", tool_config="auto")
    tracks = [t for t in track_proposals(a, precompute.min_shown_score(scene.project)) if len(t["frames"]) > 1]
    assert tracks, "the synthetic street has whole tracks to accept"
    track = tracks[-1]  # the most confident
    accept(a, track, 0)
    accept(b, track, 0)
    accept(c, track, 0, nudge=0.15)  # the third worker moved it: their own box
    submit(a, b, c)
    out = compute(a.task)
    use = out["data"]["prelabels"]["workers"]
    assert use[str(a.pk)]["share_tracks_unchanged"] == use[str(b.pk)]["share_tracks_unchanged"] == 1.0
    assert use[str(a.pk)]["unchanged"] == len(track["frames"])
    assert use[str(c.pk)]["unchanged"] == 0 and use[str(c.pk)]["share_tracks_unchanged"] == 0.0
    assert out["data"]["assignments"][str(a.pk)]["prelabels"] == use[str(a.pk)]
    clusters = out["data"]["prelabels"]["clusters"]
    assert len(clusters) == len(out["result"].clusters) >= len(track["frames"])
    for cluster, alone in zip(out["result"].clusters, clusters):
        workers = {w for w, _ in cluster.members}
        if workers == {str(a.pk), str(b.pk), str(c.pk)}:
            assert alone["shared"] == 2 and alone["independent_support"] == 2 and not alone["shared_only"]
    # without the third worker, nothing but the pre-label says the object is there
    out = compute(a.task, assignments=[a, b])
    alone = out["data"]["prelabels"]["clusters"]
    assert all(x["shared_only"] and x["independent_support"] == 1 for x in alone)
    assert out["data"]["prelabels"]["shared_only_clusters"] == len(alone)


@pytest.mark.django_db
def test_the_gold_frame_s_decoy_catches_a_worker_who_accepts_everything(scene):
    lazy = make_assignment(scene, end=3, worker="lazy", tool_config="auto")
    careful = make_assignment(scene, end=3, worker="careful", tool_config="auto")
    answer = track_proposals(lazy)
    stored = task_tracks(lazy.task)
    decoys = [t for t in stored if t.get("decoy")]
    assert len(decoys) == 1 and decoys[0]["frames"][0]["frame"] == GOLD
    assert all("decoy" not in t for t in answer) and len(answer) == len(stored)  # nothing tells it apart
    decoy_box = np.array(decoys[0]["frames"][0]["box"])
    refs = np.array([r.as_array() for r in ReferenceBox.objects.filter(frame__scene=scene, frame__index=GOLD)])
    assert bev_iou_matrix(decoy_box[None], refs)[0].max() == 0.0  # on bare ground: no object
    assert any(key == ("decoy", decoys[0]["key"]) for key, _ in shown_prelabels(lazy.task)[GOLD])
    for i, t in enumerate(answer):  # the lazy worker accepts every track, the decoy too
        accept(lazy, t, i)
    # the careful one draws what is there on the gold frame (their own boxes) and leaves the decoy
    for i, r in enumerate(ReferenceBox.objects.filter(frame__scene=scene, frame__index=GOLD)):
        create_box(careful, frame=GOLD, box=list(r.as_array()), class_name=r.class_name, source="manual",
                   track_id=i)
    submit(lazy, careful)
    use = compute(lazy.task)["data"]["prelabels"]["workers"]
    assert use[str(lazy.pk)]["unchecked"] and use[str(lazy.pk)]["unchecked_errors"] >= 1
    assert use[str(lazy.pk)]["share_tracks_unchanged"] == 1.0
    assert not use[str(careful.pk)]["unchecked"] and use[str(careful.pk)]["unchanged"] == 0


@pytest.mark.django_db
def test_a_task_without_gold_frames_gets_no_decoy_and_full_gets_no_tracks(scene):
    a = make_assignment(scene, end=3, worker="w1", tool_config="auto", gold=())
    assert a.task.gold_frames == [] and not any(t.get("decoy") for t in task_tracks(a.task))
    full = Assignment.objects.create(task=a.task, tool_config="full")
    with pytest.raises(FeatureDisabled):
        track_proposals(full)
    with pytest.raises(FeatureDisabled):
        create_box(full, frame=0, box=[5, 0, -1, 4, 1.8, 1.5, 0], class_name="Car", source="track")
