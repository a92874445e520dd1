"""The crowd admin (publish with a dry run and its cost, HITs, assignments, workers with statistics, bulk
approve/reject with feedback) and ``manage.py publish_tasks``."""

from __future__ import annotations

import io

import pytest
from botocore.stub import ANY
from django.core.management import CommandError, call_command
from django.urls import reverse
from django.utils import timezone

from tasks.models import Assignment
from tests.platform.test_crowd_fixtures import crowd_settings, hit, make_task, stubbed  # noqa: F401
from workers import backends
from workers.backends.mturk import MTurkBackend
from workers.models import CrowdAssignment, CrowdPolicy, Payment, Publication, QualificationResult, Worker, worker_of

pytestmark = pytest.mark.django_db
MODELS = ["crowdpolicy", "publication", "crowdassignment", "worker", "payment", "qualificationresult"]


def submitted(pub, n, **qa):
    """``n`` submitted built-in assignments on the publication."""
    out = []
    for i in range(n):
        w = Worker.objects.create(external_id=f"w{i}-{pub.pk}")
        a = Assignment.objects.create(task=pub.task, annotator=w.annotator, status=Assignment.Status.SUBMITTED,
                                      submitted_at=timezone.now(), **qa)
        out.append(CrowdAssignment.objects.create(assignment=a, publication=pub, external_id=f"b-{i}-{pub.pk}"))
    return out


@pytest.fixture
def builtin_pub(crowd_settings):
    task = make_task()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "builtin", stdout=io.StringIO())
    return Publication.objects.get(task=task)


@pytest.mark.parametrize("model", MODELS)
def test_changelists_render(admin_client, builtin_pub, model):
    submitted(builtin_pub, 2, agreement_iou=0.7)
    res = admin_client.get(reverse(f"admin:workers_{model}_changelist"))
    assert res.status_code == 200


def test_worker_list_shows_statistics(admin_client, builtin_pub):
    crowd = submitted(builtin_pub, 1, agreement_iou=0.75, gold_iou=0.66, gold_recall=1.0)[0]
    Payment.objects.create(key="reward-x", kind="reward", worker=worker_of(crowd.assignment),
                           assignment=crowd.assignment, backend="builtin", amount_cents=50, status="sent")
    html = admin_client.get(reverse("admin:workers_worker_changelist")).content.decode()
    assert "0.750" in html and "0.660" in html and "$0.50" in html


def test_publish_view_dry_run_then_publish(admin_client, crowd_settings):
    task = make_task(wanted=3, reward_cents=40)
    url = reverse("admin:workers_publication_publish")
    assert admin_client.get(url).status_code == 200
    form = {"project": task.scene.project.pk, "backend": "mturk", "sandbox": "on"}
    res = admin_client.post(url, form)
    html = res.content.decode()
    # 3 assignments x (40c + 8c MTurk fee) = $1.44; nothing created yet
    assert "1 of 1 task(s)" in html and "$1.44" in html and 'name="confirm" value="1"' in html
    assert not Publication.objects.exists()
    # builtin: no fee
    html = admin_client.post(url, {"project": task.scene.project.pk, "backend": "builtin"}).content.decode()
    assert "$1.20" in html
    res = admin_client.post(url, {"project": task.scene.project.pk, "backend": "builtin", "confirm": "1"}, follow=True)
    assert res.status_code == 200 and b"published 1 task(s)" in res.content.lower()
    pub = Publication.objects.get()
    assert pub.backend == "builtin" and pub.status == "published" and pub.cost_cents() == 120
    # again: nothing new
    res = admin_client.post(url, {"project": task.scene.project.pk, "backend": "builtin", "confirm": "1"}, follow=True)
    assert b"nothing to publish" in res.content.lower() and Publication.objects.count() == 1


def test_publish_view_shows_backend_errors(admin_client, crowd_settings, stubbed, monkeypatch):
    client, stub = stubbed
    monkeypatch.setattr(backends, "get_backend", lambda name, sandbox=None: MTurkBackend(client, retries=0))
    task = make_task()
    stub.add_client_error("create_hit", "RequestError", "Insufficient funds in your account.",
                          expected_params=None)
    res = admin_client.post(reverse("admin:workers_publication_publish"),
                            {"project": task.scene.project.pk, "backend": "mturk", "sandbox": "on", "confirm": "1"},
                            follow=True)
    assert b"Insufficient funds" in res.content
    assert Publication.objects.get().status == "failed"


def _action(admin_client, action, items, **extra):
    return admin_client.post(reverse("admin:workers_crowdassignment_changelist"),
                             {"action": action, "_selected_action": [c.pk for c in items], **extra}, follow=True)


def test_bulk_reject_needs_feedback_and_bulk_approve_pays(admin_client, builtin_pub):
    crowd = submitted(builtin_pub, 3)
    page = _action(admin_client, "reject_selected", crowd[:2])
    assert b"Feedback to the worker" in page.content  # the intermediate page
    page = _action(admin_client, "reject_selected", crowd[:2], apply="1", feedback="")
    assert b"feedback is required" in page.content
    assert not CrowdAssignment.objects.filter(decision="rejected").exists()
    _action(admin_client, "reject_selected", crowd[:2], apply="1", feedback="Boxes far from the objects")
    rejected = CrowdAssignment.objects.filter(decision="rejected")
    assert rejected.count() == 2 and all(c.feedback == "Boxes far from the objects" for c in rejected)
    assert all(c.decided_by == "admin" for c in rejected)
    _action(admin_client, "approve_selected", crowd[2:], apply="1", feedback="Thanks")
    assert Payment.objects.get().assignment == crowd[2].assignment
    # approving a rejected one is refused and said so
    page = _action(admin_client, "approve_selected", crowd[:1], apply="1", feedback="")
    assert b"already rejected" in page.content
    # a bonus for the approved one
    _action(admin_client, "bonus_selected", crowd[2:], apply="1", feedback="Great boxes", amount_cents="15")
    assert Payment.objects.get(kind="bonus").amount_cents == 15


def test_bulk_apply_policy(admin_client, builtin_pub):
    good = submitted(builtin_pub, 1, agreement_iou=0.9, gold_iou=0.9, gold_recall=1.0)
    page = _action(admin_client, "apply_policy_selected", good)
    assert b"approve: 1" in page.content.lower()
    assert QualificationResult.objects.get().passed


def test_publication_actions(admin_client, builtin_pub):
    url = reverse("admin:workers_publication_changelist")
    assert b"Publish tasks" in admin_client.get(url).content
    admin_client.post(url, {"action": "sync_now", "_selected_action": [builtin_pub.pk]})
    admin_client.post(url, {"action": "expire", "_selected_action": [builtin_pub.pk]})
    builtin_pub.refresh_from_db()
    assert builtin_pub.status == "expired" and builtin_pub.last_synced_at is not None


def test_policy_change_form(admin_client, builtin_pub):
    policy = CrowdPolicy.objects.get()
    assert admin_client.get(reverse("admin:workers_crowdpolicy_change", args=[policy.pk])).status_code == 200


# --- the command -------------------------------------------------------------------------------
def test_command_dry_run_and_publish(crowd_settings):
    task = make_task(wanted=2, reward_cents=50)
    out = io.StringIO()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "mturk", "--sandbox",
                 "--dry-run", stdout=out)
    text = out.getvalue()
    assert "dry run: 1 of 1 task(s)" in text and "mturk sandbox" in text and "$1.20" in text
    assert "2 x (50c + 10c fee) = 120c" in text
    assert not Publication.objects.exists()
    out = io.StringIO()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "builtin", stdout=out)
    pub = Publication.objects.get()
    assert f"published {task}" in out.getvalue() and pub.start_url in out.getvalue()


def test_command_mturk_through_the_stubbed_client(crowd_settings, stubbed, monkeypatch):
    client, stub = stubbed
    seen = {}

    def fake(name, sandbox=None):
        seen["sandbox"] = sandbox
        return MTurkBackend(client, sandbox=sandbox)

    monkeypatch.setattr(backends, "get_backend", fake)
    task = make_task()
    stub.add_response("create_hit", {"HIT": hit()}, expected_params={k: ANY for k in (
        "MaxAssignments", "AutoApprovalDelayInSeconds", "LifetimeInSeconds", "AssignmentDurationInSeconds", "Reward",
        "Title", "Keywords", "Description", "Question", "RequesterAnnotation", "UniqueRequestToken",
        "QualificationRequirements")})
    out = io.StringIO()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "mturk", "--sandbox", stdout=out)
    pub = Publication.objects.get()
    assert seen["sandbox"] is True and pub.sandbox and pub.external_id == hit()["HITId"]


def test_command_errors(crowd_settings, settings):
    with pytest.raises(CommandError, match="no project"):
        call_command("publish_tasks", "--project", "nope", "--backend", "builtin")
    task = make_task()
    settings.SITE_URL = "http://127.0.0.1:8000"
    err = io.StringIO()
    with pytest.raises(CommandError, match="could not be published"):
        call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "mturk", "--sandbox",
                     stdout=io.StringIO(), stderr=err)
    assert "HTTPS" in err.getvalue()


def test_command_goes_to_the_sandbox_unless_told_live(crowd_settings, settings):
    task = make_task()
    name = task.scene.project.name

    def where(*flags):
        out = io.StringIO()
        call_command("publish_tasks", "--project", name, "--backend", "mturk", "--dry-run", *flags, stdout=out)
        return out.getvalue().splitlines()[-1]

    assert "on mturk sandbox:" in where()
    assert "on mturk:" in where("--live")
    settings.MTURK_SANDBOX = False
    assert "on mturk:" in where()
    assert "on mturk sandbox:" in where("--sandbox")
    with pytest.raises(CommandError):
        call_command("publish_tasks", "--project", name, "--backend", "mturk", "--sandbox", "--live")
