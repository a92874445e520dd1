"""Gold frames (issue 17): spread over each task's range and enough of them that a worker's gold score
rests on at least MIN_GOLD_OBJECTS reference objects where the range has them; the review page says how
many objects a gold score is over and how sure it is."""

from __future__ import annotations

import io

import pytest
from django.core.management import call_command
from django.urls import reverse

from sane.qa.confidence import MIN_GOLD_OBJECTS
from tasks.actions.qa import run_task_qa
from tasks.actions.tasks import create_tasks_for_scene, gold_objects, pick_gold_frames
from tasks.models import Project, ReferenceBox, Scene
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401

pytestmark = pytest.mark.django_db


@pytest.fixture
def long_scene(media_dir):
    call_command("import_scenes", project="gold", synthetic=1, synthetic_frames=30, stdout=io.StringIO())
    return Scene.objects.get(project__name="gold")


def per_frame(scene) -> dict[int, int]:
    out: dict[int, int] = {}
    for index in ReferenceBox.objects.filter(frame__scene=scene).values_list("frame__index", flat=True):
        out[index] = out.get(index, 0) + 1
    return out


def test_gold_frames_are_spread_and_hold_enough_objects(long_scene):
    counts = per_frame(long_scene)
    assert counts, "the synthetic scene has reference boxes"
    frames = pick_gold_frames(long_scene, 0, 29, share=0.1, seed=5, min_objects=0)
    assert len(frames) == 3 and [f // 10 for f in frames] == [0, 1, 2]  # one in each third of the range
    # a 10-frame task at 10 %: one frame would often hold 1-3 objects; more are added until there are enough
    frames = pick_gold_frames(long_scene, 0, 9, share=0.1, seed=5)
    in_range = sum(n for i, n in counts.items() if i <= 9)
    assert gold_objects(long_scene, frames) >= min(MIN_GOLD_OBJECTS, in_range)
    assert len(frames) >= 1 and all(0 <= f <= 9 and f in counts for f in frames)
    few = pick_gold_frames(long_scene, 0, 9, share=0.1, seed=5, min_objects=1)
    assert len(few) == 1  # the share alone when it already holds enough
    assert pick_gold_frames(long_scene, 0, 9, share=0.1, seed=5) == frames  # seeded: the same every time
    assert pick_gold_frames(long_scene, 0, 9, share=0.0, seed=5) == []  # share 0 turns gold off


def test_every_new_task_has_enough_gold_objects(long_scene):
    Project.objects.filter(pk=long_scene.project_id).update(frames_per_task=6, gold_share=0.1)
    long_scene.refresh_from_db()
    counts = per_frame(long_scene)
    tasks = create_tasks_for_scene(long_scene)
    assert len(tasks) == 5
    for task in tasks:
        in_range = sum(n for i, n in counts.items() if task.frame_start <= i <= task.frame_end)
        assert gold_objects(long_scene, task.gold_frames) >= min(MIN_GOLD_OBJECTS, in_range)


def test_review_page_shows_the_objects_and_interval_of_a_gold_score(admin_client, qa_scene):
    run_task_qa(qa_scene["task"].pk)
    html = admin_client.get(reverse("review:task", args=[qa_scene["task"].pk])).content.decode()
    assert "obj.," in html and "95 %" in html
    report = qa_scene["task"].qa_reports.get()
    for gold in report.data["gold"].values():
        conf = gold["confidence"]
        assert conf["objects"] == gold["objects"] > 0
        lo, hi = conf["recall_50_ci"]
        assert lo <= gold["recall_50"] <= hi
        assert f"({gold['objects']} obj., {lo:.2f}–{hi:.2f})" in html


def test_table1_says_what_its_iou_is_over(qa_scene):
    from tasks.report_html import TABLE1_HEAD, report_context
    from tasks.reports import build_report

    run_task_qa(qa_scene["task"].pk)
    report = build_report(qa_scene["scene"].project)
    scored, drawn = TABLE1_HEAD.index("Scored objects"), TABLE1_HEAD.index("Boxes drawn")
    table = next(v for v in report_context(report).values() if isinstance(v, dict) and v.get("cls") == "table1")
    assert table["head"] == TABLE1_HEAD and len(table["rows"]) == len(report["table1"]) > 1
    for r, cells in zip(report["table1"], table["rows"]):
        assert cells[scored] == str(r["gold"]["objects"])  # the gold objects the IoU is over
        if r["setting"] != "consensus":
            assert cells[drawn] == str(r["objects"]) and r["objects"] != r["gold"]["objects"]
