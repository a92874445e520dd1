"""When QA runs by itself (issue 26): one rule, ``tasks.qa.readiness``, for the submit trigger, the expiry of
an open assignment, the sweep, the report's coverage and what the review says.

QA waits for the crowd: the wanted crowd submissions, and every crowd assignment still open. A staff
user's own assignment (the one ``demo_setup`` opens for the admin) never holds it up and never stands in
for a crowd submission; submitted, its boxes are in the QA as one more worker. A task nobody from the
crowd has worked on counts its staff submissions.
"""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.contrib.auth import get_user_model
from django.urls import reverse
from django.utils import timezone

from tasks import qa
from tasks.actions.annotation.submit import submit
from tasks.models import AnnotationTask, Assignment, Box, QAReport
from tasks.qa_jobs import qa_sweep
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401
from workers.actions.sync import expire_overdue
from workers.models import CrowdAssignment, Publication, Worker

pytestmark = pytest.mark.django_db


def _reopen(assignment) -> Assignment:
    """The assignment back at work (its boxes kept), every frame visited: a submit away from done."""
    frames = list(range(assignment.task.frame_start, assignment.task.frame_end + 1))
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.IN_PROGRESS, submitted_at=None,
                                                       visited_frames=frames)
    assignment.refresh_from_db()
    return assignment


def _staff(task, name="admin", status=Assignment.Status.ASSIGNED, boxes_of=None) -> Assignment:
    """A staff user's own assignment, as demo_setup opens it; ``boxes_of``: copy that assignment's boxes."""
    user = get_user_model().objects.get_or_create(username=name, defaults={"is_staff": True})[0]
    a = Assignment.objects.create(task=task, user=user, status=status,
                                  submitted_at=timezone.now() if status == Assignment.Status.SUBMITTED else None)
    for b in Box.objects.filter(assignment=boxes_of, deleted=False) if boxes_of else []:
        Box.objects.create(assignment=a, frame=b.frame, track_id=b.track_id, class_name=b.class_name,
                           source=b.source, **Box.geometry_kwargs(b.as_array()))
    return a


def test_an_open_staff_assignment_does_not_hold_qa_up(qa_scene, django_capture_on_commit_callbacks):
    task, carl = qa_scene["task"], _reopen(qa_scene["assignments"]["carl"])
    staff = _staff(task)
    r = qa.readiness(task)
    assert [a.pk for a in r.waiting] == [carl.pk] and [a.pk for a in r.not_waited] == [staff.pk]
    assert not r.complete and r.untaken == 0
    with django_capture_on_commit_callbacks(execute=True):
        submit(carl)  # the last crowd submission starts QA; the admin's assignment is still open
    report = QAReport.objects.get(task=task)
    assert report.data["coverage"] == {"submitted": 3, "wanted": 3, "open": 0, "partial": False, "staff": 0,
                                       "untaken": 0, "waiting_for": []}
    assert str(staff.pk) not in report.data["workers"]
    task.refresh_from_db()
    assert task.status == AnnotationTask.Status.COMPLETE and qa.is_complete(task)


def test_the_sweep_and_the_trigger_follow_the_same_rule(qa_scene):
    """The demo's situation as an older database has it: three crowd submissions, the admin's assignment open,
    no report; the periodic sweep makes it."""
    _staff(qa_scene["task"])
    assert qa_sweep(qa_scene["task"].scene.project_id) == {"reports": 1, "unchanged": 0}
    assert not qa.is_partial(QAReport.objects.get(task=qa_scene["task"]))


def test_a_staff_submission_joins_the_qa_but_does_not_stand_in_for_the_crowd(qa_scene,
                                                                            django_capture_on_commit_callbacks):
    task, carl = qa_scene["task"], _reopen(qa_scene["assignments"]["carl"])
    staff = _staff(task, status=Assignment.Status.SUBMITTED, boxes_of=qa_scene["assignments"]["alice"])
    r = qa.readiness(task)
    assert len(r.counted) == 2 and [a.pk for a in r.extra] == [staff.pk] and [a.pk for a in r.waiting] == [carl.pk]
    assert not r.complete  # two crowd submissions of three, whatever the staff did
    with django_capture_on_commit_callbacks(execute=True):
        submit(carl)
    report = QAReport.objects.get(task=task)
    assert str(staff.pk) in report.data["workers"] and len(report.data["workers"]) == 4
    assert report.data["assignments"][str(staff.pk)]["trust"] == qa.STAFF_TRUST
    cov = report.data["coverage"]
    assert (cov["submitted"], cov["wanted"], cov["staff"], cov["partial"]) == (3, 3, 1, False)


def test_a_task_done_in_house_counts_its_staff_submissions(qa_scene):
    scene = qa_scene["task"].scene
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=3, assignments_wanted=2)
    first = _staff(task, "ann", status=Assignment.Status.SUBMITTED)
    _staff(task, "ben")  # still at work: a staff member's own, not waited for
    r = qa.readiness(task)
    assert [a.pk for a in r.counted] == [first.pk] and r.untaken == 1 and not r.complete
    assert r.waiting_text() == "1 more submission (nobody has taken it yet)"
    _staff(task, "cat", status=Assignment.Status.SUBMITTED)
    assert qa.is_complete(task)


def test_the_expiry_of_the_last_open_crowd_assignment_starts_qa(qa_scene, django_capture_on_commit_callbacks):
    """Three crowd submissions are in; a fourth worker took a slot and went away. When the crowd expires that
    assignment, nothing is left to wait for: QA runs then, not at the next sweep."""
    task = qa_scene["task"]
    pub = Publication.objects.create(task=task, backend="builtin", request_token="t-26", reward_cents=10,
                                     max_assignments=4, assignment_duration_s=600, lifetime_s=86400,
                                     status=Publication.Status.PUBLISHED, external_id="builtin-26")
    dan = Assignment.objects.create(task=task, annotator=Worker.objects.create(external_id="dan").annotator,
                                    status=Assignment.Status.IN_PROGRESS)
    CrowdAssignment.objects.create(assignment=dan, publication=pub, external_id="b-dan")
    Assignment.objects.filter(pk=dan.pk).update(created_at=timezone.now() - timedelta(hours=1))
    assert qa.readiness(task).waiting_text() == f"dan #{dan.pk} (in progress)"
    with django_capture_on_commit_callbacks(execute=True):
        assert qa_sweep(task.scene.project_id) == {"reports": 0, "unchanged": 0}  # QA waits for dan
    with django_capture_on_commit_callbacks(execute=True):
        assert expire_overdue(pub) == 1
    report = QAReport.objects.get(task=task)
    assert not qa.is_partial(report) and report.data["coverage"]["submitted"] == 3
    with django_capture_on_commit_callbacks(execute=True):
        assert expire_overdue(pub) == 0  # nothing expired: nothing queued, still one report
    assert QAReport.objects.filter(task=task).count() == 1


def test_a_partial_qa_says_so_in_one_sentence(admin_client, qa_scene):
    task = qa_scene["task"]
    bob, carl = (_reopen(qa_scene["assignments"][n]) for n in ("bob", "carl"))
    _staff(task)
    res = admin_client.post(reverse("review:run_qa", args=[task.pk]), HTTP_ACCEPT="application/json").json()
    assert res["partial"]
    assert res["message"] == (f"Partial QA on 1 of 3 wanted submissions, so no scores, trust or pay yet: QA runs "
                              f"again by itself when bob #{bob.pk} (in progress) and carl #{carl.pk} (in progress) "
                              "are in.")
    page = admin_client.get(reverse("review:task", args=[task.pk])).content.decode()
    assert res["message"] in page


def test_the_review_says_whom_qa_waits_for(admin_client, qa_scene):
    task, carl = qa_scene["task"], _reopen(qa_scene["assignments"]["carl"])
    Assignment.objects.filter(pk=qa_scene["assignments"]["bob"].pk).delete()  # a slot nobody has taken
    staff = _staff(task)
    index = admin_client.get(reverse("review:index")).content.decode()
    waits = f"QA waits for carl #{carl.pk} (in progress) and 1 more submission (nobody has taken it yet)"
    assert f"QA pending: 1 of 3 submitted; {waits}" in index
    page = admin_client.get(reverse("review:task", args=[task.pk])).content.decode()
    assert waits in page
    rows = {a: page.split(f'data-assignment="{a}"', 1)[1].split("</tr>", 1)[0] for a in (carl.pk, staff.pk)}
    assert "QA waits for it" in rows[carl.pk] and "in progress" in rows[carl.pk] and "crowd" in rows[carl.pk]
    assert "not waited for (staff&#x27;s own)" in rows[staff.pk] and "assigned" in rows[staff.pk]


def test_frame_data_before_qa_lists_the_submitted_boxes(admin_client, qa_scene):
    task = qa_scene["task"]
    alice, bob = qa_scene["assignments"]["alice"], qa_scene["assignments"]["bob"]
    _reopen(bob)
    _reopen(qa_scene["assignments"]["carl"])
    data = admin_client.get(reverse("review:frame_data", args=[task.pk, 3])).json()
    assert data["report"] is None and [w["assignment"] for w in data["workers"]] == [alice.pk]
    assert len(data["workers"][0]["boxes"]) == Box.objects.filter(assignment=alice, frame__index=3).count() > 0
    # a partial report on alice, then bob's submission: bob's boxes are shown beside the report's
    admin_client.post(reverse("review:run_qa", args=[task.pk]))
    Assignment.objects.filter(pk=bob.pk).update(status=Assignment.Status.SUBMITTED)
    data = admin_client.get(reverse("review:frame_data", args=[task.pk, 3])).json()
    assert [(w["assignment"], w["in_report"]) for w in data["workers"]] == [(alice.pk, True), (bob.pk, False)]
    assert len(data["workers"][1]["boxes"]) == Box.objects.filter(assignment=bob, frame__index=3).count() > 0
    assert len({w["colour"] for w in data["workers"]}) == 2


def test_short_labels_keep_both_ends():
    assert qa.short_label("builtin:sim-1-s0-w0") == "sim-1-s0-w0"
    assert qa.short_label("alice") == "alice"
    long = qa.short_label("mturk:A1B2C3D4E5F6G7H8")
    assert len(long) == qa.SHORT_LABEL and long.startswith("A1B2C") and long.endswith("F6G7H8")
