"""The reviewer's view of tasks in progress (issue 17): the index lists every task with a submission and
its state; a reviewer can run QA early on what is in (a partial report that scores nobody and moves no
trust); QA runs by itself when the last assignment is submitted; accepting the consensus takes the
trust-weighted result."""

from __future__ import annotations

import pytest
from django.urls import reverse

from tasks import signals
from tasks.actions.qa import accept_boxes, run_task_qa
from tasks.models import AnnotationTask, Annotator, Assignment, ConsensusBox, QAReport
from tasks.qa import is_partial
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401
from workers.models import TrustChange

pytestmark = pytest.mark.django_db


@pytest.fixture
def one_in(qa_scene):
    """alice has submitted; bob and carl are still at work."""
    for name in ("bob", "carl"):
        Assignment.objects.filter(pk=qa_scene["assignments"][name].pk).update(status=Assignment.Status.IN_PROGRESS,
                                                                               submitted_at=None)
    return qa_scene


def test_index_lists_a_task_with_one_submission_and_its_state(admin_client, one_in):
    task = one_in["task"]
    html = admin_client.get(reverse("review:index")).content.decode()
    assert "No task" not in html
    assert f'data-task="{task.pk}" data-qa="pending"' in html
    assert "QA pending: 1 of 3 submitted" in html and reverse("review:task", args=[task.pk]) in html
    page = admin_client.get(reverse("review:task", args=[task.pk])).content.decode()
    assert 'data-state="pending"' in page and "Run QA now on the 1 of 3 in" in page
    assert "alice" in page  # the submissions are listed before any report


def test_a_task_with_nothing_submitted_is_not_listed(admin_client, qa_scene):
    Assignment.objects.filter(task=qa_scene["task"]).update(status=Assignment.Status.ASSIGNED)
    html = admin_client.get(reverse("review:index")).content.decode()
    assert f'data-task="{qa_scene["task"].pk}"' not in html and "No task has a submission yet." in html


def test_early_qa_is_partial_then_the_last_submission_runs_qa(admin_client, one_in,
                                                              django_capture_on_commit_callbacks):
    task, alice = one_in["task"], one_in["assignments"]["alice"]
    trust_before = Annotator.objects.get(pk=alice.annotator_id).trust
    res = admin_client.post(reverse("review:run_qa", args=[task.pk]), HTTP_ACCEPT="application/json").json()
    assert res["partial"] and "1 of 3" in res["message"]
    report = QAReport.objects.get(task=task)
    assert is_partial(report) and report.data["coverage"]["submitted"] == 1
    # it shows alice's boxes to the reviewer ...
    data = admin_client.get(reverse("review:frame_data", args=[task.pk, 3])).json()
    assert [w["label"] for w in data["workers"]] == ["alice"] and data["workers"][0]["boxes"]
    assert ConsensusBox.objects.filter(report=report).exists()
    html = admin_client.get(reverse("review:index")).content.decode()
    assert 'data-qa="partial"' in html and "partial QA on 1 of 3 submitted" in html
    # ... but scores nobody, moves no trust, leaves the task's status
    alice.refresh_from_db()
    task.refresh_from_db()
    assert alice.agreement_iou is None and alice.gold_iou is None and task.status == AnnotationTask.Status.PUBLISHED
    assert not TrustChange.objects.exists()
    assert Annotator.objects.get(pk=alice.annotator_id).trust == trust_before
    # the last two come in: the second submission's signal queues nothing, the last one's runs QA
    for n, name in enumerate(("bob", "carl")):
        a = one_in["assignments"][name]
        Assignment.objects.filter(pk=a.pk).update(status=Assignment.Status.SUBMITTED)
        a.refresh_from_db()
        with django_capture_on_commit_callbacks(execute=True):
            signals.assignment_submitted.send_robust(sender=Assignment, assignment=a)
        assert QAReport.objects.filter(task=task).count() == 1 + n
    final = QAReport.objects.filter(task=task).order_by("-pk").first()
    assert not is_partial(final) and final.data["coverage"] == {"submitted": 3, "wanted": 3, "open": 0,
                                                                "partial": False, "staff": 0, "untaken": 0,
                                                                "waiting_for": []}
    task.refresh_from_db()
    alice.refresh_from_db()
    assert task.status == AnnotationTask.Status.COMPLETE and alice.agreement_iou is not None
    assert TrustChange.objects.count() == 3


def test_a_partial_report_becomes_the_task_report_when_nothing_more_comes(one_in):
    """QA ran early on alice alone; then the task is cut to one wanted assignment and the others are
    dropped: the same submissions, so the same report, now complete, scored and announced."""
    task, alice = one_in["task"], one_in["assignments"]["alice"]
    assert run_task_qa(task.pk)["partial"]
    Assignment.objects.filter(task=task).exclude(pk=alice.pk).update(status=Assignment.Status.EXPIRED)
    AnnotationTask.objects.filter(pk=task.pk).update(assignments_wanted=1)
    out = run_task_qa(task.pk)
    assert "partial" not in out and "announced" in out
    report = QAReport.objects.get(task=task)
    assert not is_partial(report)
    alice.refresh_from_db()
    assert alice.gold_iou is not None and TrustChange.objects.filter(assignment=alice).exists()
    assert run_task_qa(task.pk)["skipped"]


def test_accepting_the_consensus_takes_the_trust_weighted_result(qa_scene):
    run_task_qa(qa_scene["task"].pk)
    report = QAReport.objects.get(task=qa_scene["task"])
    in_result = {c["cluster"] for c in report.data["clusters"] if c["in_result"]}
    n = accept_boxes(report)
    assert n == len(in_result)
    assert set(ConsensusBox.objects.filter(report=report, accepted=True).values_list("cluster", flat=True)) == in_result
