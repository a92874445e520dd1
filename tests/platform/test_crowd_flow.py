"""The built-in crowd flow end to end, its limits, and what a worker can (not) see.

start link -> worker -> annotate -> submit -> completion code -> QA-based approval -> payment record.
``test_builtin_flow_through_the_annotation_api`` annotates and submits through the annotation tool's API
(issue 8); the other tests store Box rows through the model and mark the assignment submitted the way
that API's submit action does (status, submitted_at, then ``on_assignment_submitted``). The QA fields
are set as the QA job sets them.
"""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.test import Client
from django.utils import timezone

from tasks.actions.annotators import set_blocked
from tasks.models import AnnotationTask, Assignment, Box
from tests.platform.test_crowd_fixtures import REFERENCE, crowd_settings, make_task, same_page  # noqa: F401
from workers import jobs, links
from workers.actions.policy import judge
from workers.actions.publishing import publish_project
from workers.actions.submission import on_assignment_submitted
from workers.actions.sync import sync_publication
from workers.errors import CrowdError
from workers.models import CrowdPolicy, Payment, Publication, QualificationResult, Worker, worker_of

pytestmark = pytest.mark.django_db


def publish(task, **policy) -> Publication:
    CrowdPolicy.objects.update_or_create(project=task.scene.project, defaults=policy)
    result = publish_project(task.scene.project, "builtin")
    assert not result.errors
    return Publication.objects.get(task=task, backend="builtin")


def start(client: Client, pub: Publication, pid: str | None = None):
    path = pub.start_url.split("://", 1)[1].split("/", 1)[1]
    return client.post("/" + path, {"pid": pid} if pid else {})


def signed_of(response) -> str:
    assert response.status_code == 302, response.content
    return response["Location"].rstrip("/").rsplit("/", 1)[-1]


def annotate_and_submit(assignment: Assignment, offset: float) -> dict:
    """Boxes on every frame (offset from the reference: a careful or a careless worker), then submit."""
    for frame in assignment.task.scene.frames.all():
        Box.objects.create(assignment=assignment, frame=frame, track_id=1, class_name="Car", source="one_click",
                           **{**REFERENCE, "x": REFERENCE["x"] + offset})
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.SUBMITTED, submitted_at=timezone.now())
    return on_assignment_submitted(assignment)


def test_builtin_flow_end_to_end(crowd_settings):
    task = make_task(wanted=2, reward_cents=50)
    pub = publish(task, bonus_cents=20, bonus_min_agreement_iou=0.8,
                  completion_redirect_url="https://app.prolific.com/submissions/complete?cc={code}")
    assert pub.status == "published" and pub.start_url.startswith("https://sane.example.org/crowd/start/")
    careful, careless, late = Client(), Client(), Client()

    # start link -> worker -> assignment -> the annotation page (by its signed capability link)
    page = careful.get(pub.start_url.replace("https://sane.example.org", ""))
    assert page.status_code == 200 and b"Start the task" in page.content
    res = start(careful, pub, pid="PID-careful")
    signed = signed_of(res)
    assert res["Location"].startswith("/annotate/") or res["Location"].startswith("/crowd/a/")
    a1 = links.assignment_from_link(signed)
    assert worker_of(a1).external_id == "PID-careful" and a1.task == task and a1.status == "assigned"
    a2 = links.assignment_from_link(signed_of(start(careless, pub, pid="PID-careless")))
    assert worker_of(a2) != worker_of(a1)
    # the task is full: a third visitor gets no assignment
    full = start(late, pub, pid="PID-late")
    assert full.status_code == 409 and b"all assignments" in full.content

    # annotate -> submit -> completion code
    answer = annotate_and_submit(a1, offset=0.05)
    code = answer["completion_code"]
    assert answer["backend"] == "builtin" and len(code) == 11
    assert answer["redirect_url"] == f"https://app.prolific.com/submissions/complete?cc={code}"
    done = careful.get(answer["next_url"])
    assert done.status_code == 200 and code.encode() in done.content
    assert on_assignment_submitted(a1)["completion_code"] == code  # once made, always the same
    annotate_and_submit(a2, offset=2.0)
    # a returning worker lands on the completion page, not back in the tool
    assert same_page(start(careful, pub, pid="PID-careful")["Location"], answer["next_url"])

    # before QA has scored them, nothing is decided
    summary = jobs.apply_approval_policy(task_id=task.pk)
    assert summary["wait"] == 2 and not Payment.objects.exists()

    # QA (issue 10) fills these; the policy reads them
    Assignment.objects.filter(pk=a1.pk).update(agreement_iou=0.86, gold_iou=0.82, gold_recall=1.0)
    Assignment.objects.filter(pk=a2.pk).update(agreement_iou=0.21, gold_iou=0.05, gold_recall=0.0)
    summary = jobs.apply_approval_policy(task_id=task.pk)
    assert summary["approve"] == 1 and summary["reject"] == 1 and summary["bonus"] == 1 and not summary["errors"]

    a1.refresh_from_db(), a2.refresh_from_db()
    assert a1.status == "approved" and a2.status == "rejected"
    reward = Payment.objects.get(assignment=a1, kind="reward")
    bonus = Payment.objects.get(assignment=a1, kind="bonus")
    assert (reward.amount_cents, reward.status, reward.worker) == (50, "sent", worker_of(a1))
    assert (bonus.amount_cents, bonus.status) == (20, "sent")
    assert not Payment.objects.filter(assignment=a2).exists()
    assert "agreement IoU 0.21 < 0.50" in a2.crowd.feedback and "gold recall 0.00 < 0.50" in a2.crowd.feedback
    assert QualificationResult.objects.get(worker=worker_of(a1), name="gold").passed
    assert not QualificationResult.objects.get(worker=worker_of(a2), name="gold").passed
    stats = Worker.objects.with_stats().get(pk=worker_of(a1).pk)
    assert (stats.n_assignments, stats.n_approved, stats.n_rejected) == (1, 1, 0)
    assert worker_of(a1).paid_cents() == 70

    # applying the policy again decides nothing twice
    assert jobs.apply_approval_policy(task_id=task.pk)["approve"] == 0
    assert Payment.objects.count() == 2


def test_resume_and_participant_ids_cannot_be_claimed(crowd_settings):
    pub = publish(make_task(wanted=3))
    mine, other = Client(), Client()
    first = signed_of(start(mine, pub, pid="P1"))
    assert signed_of(start(mine, pub, pid="P1")).split(":")[0] == first.split(":")[0]  # resumed, same token
    assert signed_of(start(mine, pub)).split(":")[0] == first.split(":")[0]  # the session remembers the worker
    # someone else typing P1 gets nothing of P1's
    stolen = start(other, pub, pid="P1")
    assert stolen.status_code == 403 and b"another browser" in stolen.content
    assert Assignment.objects.count() == 1
    # invitees without a participant id get anonymous workers of their own
    anon = links.assignment_from_link(signed_of(start(other, pub)))
    assert worker_of(anon).external_id.startswith("anon-") and Assignment.objects.count() == 2
    assert start(Client(), pub, pid="bad id!").status_code == 400


def test_links_give_access_to_their_own_assignment_only(crowd_settings, client):
    pub = publish(make_task(wanted=3))
    s1 = signed_of(start(Client(), pub, pid="P1"))
    s2 = signed_of(start(Client(), pub, pid="P2"))
    a1, a2 = links.assignment_from_link(s1), links.assignment_from_link(s2)
    page = client.get(f"/crowd/a/{s1}/")
    assert page.status_code == 200 and b"frames 0 to 2" in page.content
    # another token under my signature, a bare token, a made-up value: refused
    forged = a2.token + s1[len(a1.token):]
    for value in (forged, a2.token, "x:y:z"):
        assert client.get(f"/crowd/a/{value}/").status_code == 403
        assert client.get(f"/crowd/done/{value}/").status_code == 403
    with pytest.raises(links.InvalidLink, match="expired"):
        links.assignment_from_link(s1, max_age=-1)
    # no page a worker sees carries a reference box
    for path in (f"/crowd/a/{s1}/", pub.start_url.replace("https://sane.example.org", "")):
        text = client.get(path).content.decode()
        for value in REFERENCE.values():
            assert f"{value}" not in text and f"{value:.2f}" not in text


def test_completion_page_waits_for_submission(crowd_settings, client):
    pub = publish(make_task())
    s1 = signed_of(start(client, pub))
    res = client.get(f"/crowd/done/{s1}/")
    assert res.status_code == 409 and b"completion-code" not in res.content
    with pytest.raises(CrowdError, match="not submitted"):
        on_assignment_submitted(links.assignment_from_link(s1))


def test_study_wide_completion_code(crowd_settings, client):
    pub = publish(make_task(), completion_code="C1A2B3")
    a = links.assignment_from_link(signed_of(start(client, pub)))
    assert annotate_and_submit(a, 0.0)["completion_code"] == "C1A2B3"


def test_staff_assignment_has_no_crowd_side():
    task = make_task()
    a = Assignment.objects.create(task=task, status=Assignment.Status.SUBMITTED)
    assert on_assignment_submitted(a) == {"backend": None, "next_url": None}


def test_per_worker_limit_blocked_and_qualification(crowd_settings):
    first = make_task(name="limits")
    second = AnnotationTask.objects.create(scene=first.scene, frame_start=3, frame_end=3, assignments_wanted=2)
    pub1 = publish(first, max_assignments_per_worker=1)
    pub2 = Publication.objects.get(task=second)
    c = Client()
    signed_of(start(c, pub1, pid="P1"))
    res = start(c, pub2, pid="P1")
    assert res.status_code == 403 and b"limit of 1" in res.content
    # blocked
    set_blocked(Worker.objects.filter(external_id="P1").values_list("annotator_id", flat=True), True)
    CrowdPolicy.objects.filter(project=first.scene.project).update(max_assignments_per_worker=10)
    assert start(c, pub2, pid="P1").status_code == 403
    assert start(c, pub1, pid="P1").status_code == 403  # not even back into the assignment it had
    # a required qualification
    CrowdPolicy.objects.filter(project=first.scene.project).update(required_qualification="gold")
    c2 = Client()
    res = start(c2, pub2, pid="P2")
    assert res.status_code == 403 and b"qualification" in res.content
    QualificationResult.objects.create(worker=Worker.objects.get(external_id="P2"), project=first.scene.project,
                                       name="gold", passed=True, score=0.9)
    assert start(c2, pub2, pid="P2").status_code == 302


def test_overdue_assignments_expire_and_free_their_slot(crowd_settings):
    pub = publish(make_task(wanted=1), assignment_duration_s=60)
    a = links.assignment_from_link(signed_of(start(Client(), pub)))
    assert start(Client(), pub).status_code == 409
    Assignment.objects.filter(pk=a.pk).update(created_at=timezone.now() - timedelta(minutes=5))
    assert sync_publication(pub)["expired"] == 1
    assert start(Client(), pub).status_code == 302


def test_closed_publication_refuses(crowd_settings):
    pub = publish(make_task())
    Publication.objects.filter(pk=pub.pk).update(status=Publication.Status.EXPIRED)
    res = start(Client(), pub)
    assert res.status_code == 403 and b"no longer offered" in res.content


def _submitted(task, **qa) -> Assignment:
    worker = Worker.objects.create(external_id=f"w{Assignment.objects.count()}")
    a = Assignment.objects.create(task=task, annotator=worker.annotator, status=Assignment.Status.SUBMITTED,
                                  submitted_at=timezone.now(), **qa)
    return a


@pytest.mark.parametrize("qa, policy, action, reason", [
    ({}, {}, "wait", "waiting for QA (gold scores, agreement)"),
    ({"agreement_iou": 0.9, "gold_iou": 0.9, "gold_recall": 1.0}, {}, "approve", "passed QA"),
    ({"agreement_iou": 0.4, "gold_iou": 0.9, "gold_recall": 1.0}, {}, "reject", "agreement IoU 0.40 < 0.50"),
    ({"agreement_iou": 0.4, "gold_iou": 0.9, "gold_recall": 1.0}, {"auto_reject": False}, "hold", "agreement IoU"),
    ({"agreement_iou": 0.9, "gold_iou": 0.9, "gold_recall": 1.0}, {"min_trust": 0.9}, "hold", "trust score 0.50"),
    ({"agreement_iou": 0.9, "gold_iou": 0.9, "gold_recall": 1.0}, {"auto_approve": False}, "hold", "automatic"),
    ({"agreement_iou": 0.9, "gold_iou": 0.9, "gold_recall": 0.3}, {"min_gold_recall": 0.6}, "reject", "gold recall"),
])
def test_policy_verdicts(qa, policy, action, reason):
    task = make_task(wanted=2)
    a = _submitted(task, **qa)
    p = CrowdPolicy.for_project(task.scene.project)
    for k, v in policy.items():
        setattr(p, k, v)
    verdict = judge(a, p)
    assert verdict.action == action and reason in verdict.reason


def test_policy_approves_when_qa_never_comes():
    task = make_task(wanted=2)
    a = _submitted(task)
    Assignment.objects.filter(pk=a.pk).update(submitted_at=timezone.now() - timedelta(days=3))
    a.refresh_from_db()
    verdict = judge(a, CrowdPolicy.for_project(task.scene.project))
    assert verdict.action == "approve" and "no QA result" in verdict.reason


def test_policy_bonus_threshold():
    task = make_task(wanted=2)
    p = CrowdPolicy.for_project(task.scene.project)
    p.bonus_cents, p.bonus_min_agreement_iou = 15, 0.8
    assert judge(_submitted(task, agreement_iou=0.85, gold_iou=0.9, gold_recall=1.0), p).bonus_cents == 15
    assert judge(_submitted(task, agreement_iou=0.75, gold_iou=0.9, gold_recall=1.0), p).bonus_cents == 0
    # single-assignment tasks without gold frames need no QA result at all
    solo = make_task(name="solo", wanted=1, gold=False)
    assert judge(_submitted(solo), CrowdPolicy.for_project(solo.scene.project)).action == "approve"


def test_builtin_flow_through_the_annotation_api(crowd_settings):
    """The same flow with the annotation tool's API doing the annotating and the submitting."""
    task = make_task(wanted=2)
    pub = publish(task)
    browser = Client()
    signed = signed_of(start(browser, pub, pid="PID-api"))
    a = links.assignment_from_link(signed)
    other = links.assignment_from_link(signed_of(start(Client(), pub, pid="PID-other")))
    api = f"/api/assignments/{a.pk}/"
    cap = {"HTTP_X_SANE_CAPABILITY": signed}
    detail = browser.get(api, **cap)
    assert detail.status_code == 200 and detail.json()["id"] == a.pk
    # my link opens my assignment only; no answer carries a reference box
    assert browser.get(f"/api/assignments/{other.pk}/", **cap).status_code == 403
    assert browser.get(f"/api/assignments/{other.pk}/boxes/", **cap).status_code == 403
    events = [{"uid": f"v{i}", "kind": "frame_view", "frame": i} for i in range(3)]
    assert browser.post(api + "events/", {"events": events}, content_type="application/json", **cap).status_code == 200
    box = [REFERENCE[k] + 0.25 for k in ("x", "y", "z", "length", "width", "height", "yaw")]
    made = browser.post(api + "boxes/", {"frame": 0, "class_name": "Car", "source": "one_click", "box": box},
                        content_type="application/json", **cap)
    assert made.status_code == 201
    answers = [detail, made, browser.get(api + "boxes/", **cap), browser.get(api + "frames/0/proposals/", **cap)]
    submitted = browser.post(api + "submit/", content_type="application/json", **cap)
    assert submitted.status_code == 200, submitted.content
    crowd = submitted.json()["crowd"]
    assert crowd["backend"] == "builtin" and crowd["completion_code"]
    page = browser.get(crowd["next_url"])
    assert crowd["completion_code"].encode() in page.content
    for res in answers:  # only the worker's own box: no reference value in any answer
        assert res.status_code in (200, 201)
        text = res.content.decode()
        for value in REFERENCE.values():
            assert f"{value}" not in text
    # QA as the QA job would fill it, then the policy and the ledger
    Assignment.objects.filter(pk=a.pk).update(agreement_iou=0.9, gold_iou=0.9, gold_recall=1.0)
    assert jobs.apply_approval_policy(task_id=task.pk)["approve"] == 1
    assert Payment.objects.get(assignment=a).status == "sent"
