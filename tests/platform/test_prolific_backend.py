"""The Prolific back end end to end against a fake Prolific (tests/platform/fake_prolific.py) in its own
process on 127.0.0.1: the admin's dry run and publish, a participant's whole task through the study URL,
the completion code back to Prolific, webhooks and sync, approval, rejection, a bonus paid once after a retry,
and each failure (401, 403, 404, 429, 5xx, time-out) with what the manager sees and the rows left."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlsplit

import pytest
import requests
from django.core.management import call_command
from django.core.management.base import CommandError
from django.urls import reverse
from django.utils import timezone

from tasks.models import Assignment
from tests.platform.test_crowd_fixtures import SITE, crowd_settings, make_task  # noqa: F401
from workers import links
from workers.actions import decisions
from workers.actions.submission import on_assignment_submitted
from workers.actions.sync import sync_publication
from workers.backends.prolific import completion_code
from workers.errors import CrowdError, CrowdRequestError, CrowdServiceError
from workers.models import CrowdAssignment, CrowdPolicy, Payment, Publication, Worker

pytestmark = pytest.mark.django_db
TOKEN = "fake-prolific-token-7f3a"
HOOK_SECRET = "hook-secret-91c2"
ROOT = Path(__file__).resolve().parents[2]
LONG_REASON = ("Your boxes did not match the other annotators' boxes nor the checked frames: several cars were "
               "missed and the boxes drawn were far too large.")


@pytest.fixture(scope="module")
def fake_server():
    """The fake Prolific, a process of its own on a free port; its base URL."""
    proc = subprocess.Popen([sys.executable, "-m", "tests.platform.fake_prolific", "--token", TOKEN,
                             "--hook-secret", HOOK_SECRET, "--fee-rate", "0.333"], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        match = re.search(r"http://127\.0\.0\.1:\d+", line)
        assert match, f"the fake Prolific did not start: {line!r}"
        yield match.group(0)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


class Fake:
    def __init__(self, base: str):
        self.base = base
        requests.post(f"{base}/_fake/reset", timeout=5)

    def state(self) -> dict:
        return requests.get(f"{self.base}/_fake/state", timeout=5).json()

    def fail(self, path: str, method: str = "POST", **rule):
        requests.post(f"{self.base}/_fake/fail", json={"path": path, "method": method, **rule}, timeout=5)

    def participant(self, study_id: str, pid: str) -> dict:
        res = requests.post(f"{self.base}/_fake/participant", json={"study_id": study_id, "participant_id": pid},
                            timeout=5)
        assert res.status_code == 200, res.text
        return res.json()

    def hooks(self) -> list[dict]:
        return requests.get(f"{self.base}/_fake/hooks", timeout=5).json()["hooks"]

    def studies(self) -> list[dict]:
        return list(self.state()["studies"].values())


@pytest.fixture
def fake(fake_server, crowd_settings):  # noqa: F811
    crowd_settings.PROLIFIC_TOKEN = TOKEN
    crowd_settings.PROLIFIC_API_URL = f"{fake_server}/api/v1"
    crowd_settings.PROLIFIC_COMPLETION_URL = f"{fake_server}/submissions/complete?cc={{code}}"
    crowd_settings.PROLIFIC_WEBHOOK_SECRET = HOOK_SECRET
    crowd_settings.PROLIFIC_TIMEOUT_S = 1.0
    crowd_settings.PROLIFIC_RETRIES = 2
    crowd_settings.PROLIFIC_MAX_RETRY_WAIT_S = 0.0  # a 429 asking for any wait is shown, never slept through
    return Fake(fake_server)


def prolific_task(wanted=2, reward=50, fee=0.333):
    task = make_task(name=f"prolific-{wanted}-{reward}", wanted=wanted, reward_cents=reward)
    CrowdPolicy.objects.create(project=task.scene.project, prolific_fee_rate=fee, estimated_minutes=10,
                               bonus_cents=25)
    return task


def messages_of(response) -> list[str]:
    return [str(m) for m in response.context["messages"]]


def dry_run(admin_client, task):
    res = admin_client.post(reverse("admin:workers_publication_publish"),
                            {"project": task.scene.project.pk, "backend": "prolific"})
    html = res.content.decode()
    digest = re.search(r'name="plan_digest" value="(\w+)"', html)
    return html, (digest.group(1) if digest else "")


def publish(admin_client, task, digest):
    return admin_client.post(reverse("admin:workers_publication_publish"),
                             {"project": task.scene.project.pk, "backend": "prolific", "confirm": "1",
                              "plan_digest": digest}, follow=True)


def start(client, url: str):
    parts = urlsplit(url)
    return client.get(parts.path + "?" + parts.query)


def submit(assignment: Assignment) -> dict:
    """What the annotation tool's submit does: the work saved, then the crowd hook."""
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.SUBMITTED, submitted_at=timezone.now())
    return on_assignment_submitted(assignment)


def deliver_hooks(client, fake, since=0) -> list[int]:
    codes = []
    for hook in fake.hooks()[since:]:
        res = client.post(reverse("workers:prolific_hook"), data=hook["body"], content_type="application/json",
                          headers=hook["headers"])
        codes.append(res.status_code)
    return codes


# --- the whole flow ----------------------------------------------------------------------------------
def test_whole_flow_admin_worker_sync_decide_bonus(admin_client, client, fake):
    task = prolific_task()
    html, digest = dry_run(admin_client, task)
    assert "Prolific service fee 33.3 %" in html
    assert "2 assignment(s), cost $1.34" in html  # 2 x (50c + 17c fee)
    assert fake.studies() == [] and Publication.objects.count() == 0  # the dry run calls and writes nothing

    res = publish(admin_client, task, "")  # a confirmation that did not come from the dry run
    assert "the plan changed since the dry run you saw (or none was seen)" in " ".join(messages_of(res))
    assert fake.studies() == [] and Publication.objects.count() == 0

    res = publish(admin_client, task, digest)
    assert "published 1 task(s) on prolific: their start links are below" in messages_of(res)
    pub = Publication.objects.get()
    [study] = fake.studies()
    code = completion_code(pub.request_token)
    assert pub.status == "published" and pub.external_id == study["id"] and study["status"] == "ACTIVE"
    assert pub.fee_cents == 17 and pub.cost_cents() == 134
    assert study["external_study_url"] == (f"{SITE}/crowd/prolific/{pub.slug}/?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}"
                                           "&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}")
    assert (study["total_available_places"], study["reward"], study["estimated_completion_time"]) == (2, 50, 10)
    assert study["completion_codes"] == [{"code": code, "code_type": "COMPLETED",
                                          "actions": [{"action": "MANUALLY_REVIEW"}]}]
    assert study["internal_name"] == f"sane:{pub.slug}" and study["prolific_id_option"] == "url_parameters"

    # a participant takes the study: Prolific opens our page with their ids
    p1 = fake.participant(study["id"], "5f1e00000000000000000001")
    res = start(client, p1["url"])
    assert res.status_code == 302
    crowd = CrowdAssignment.objects.select_related("assignment").get()
    assert crowd.external_id == p1["session_id"]
    assert links.token_from_link(res["Location"].rstrip("/").rsplit("/", 1)[1]) == crowd.assignment.token
    assert Worker.objects.get(backend="prolific").external_id == "5f1e00000000000000000001"
    assert start(client, p1["url"]).status_code == 302 and Assignment.objects.count() == 1  # twice: the same one
    no_ids = client.get(f"/crowd/prolific/{pub.slug}/?PROLIFIC_PID=5f1e00000000000000000009")
    assert no_ids.status_code == 400 and b"lacks STUDY_ID, SESSION_ID" in no_ids.content
    assert Assignment.objects.count() == 1

    # submit -> our done page -> back to Prolific with the study's code
    result = submit(crowd.assignment)
    assert result["redirect_url"] == f"{fake.base}/submissions/complete?cc={code}"
    done = client.get(links.done_path(crowd.assignment))
    assert done.status_code == 302 and done["Location"] == result["redirect_url"]
    landed = requests.get(done["Location"], headers={"X-Fake-Participant": "5f1e00000000000000000001"}, timeout=5)
    assert landed.status_code == 200
    assert fake.state()["submissions"][p1["session_id"]]["status"] == "AWAITING REVIEW"
    again = start(client, p1["url"])  # back after submitting: the done page, no second assignment
    assert again.status_code == 302 and "/crowd/done/" in again["Location"] and Assignment.objects.count() == 1

    # a second participant, then webhooks: signed, checked, each syncs the study
    p2 = fake.participant(study["id"], "5f1e00000000000000000002")
    start(client, p2["url"])
    second = CrowdAssignment.objects.get(external_id=p2["session_id"]).assignment
    submit(second)
    requests.get(f"{fake.base}/submissions/complete?cc={code}", timeout=5,
                 headers={"X-Fake-Participant": "5f1e00000000000000000002"})
    assert deliver_hooks(client, fake) == [200, 200]
    assert set(CrowdAssignment.objects.values_list("remote_status", flat=True)) == {"Submitted"}
    forged = fake.hooks()[0]
    bad = client.post(reverse("workers:prolific_hook"), data=forged["body"].replace("AWAITING", "X"),
                      content_type="application/json", headers=forged["headers"])
    assert bad.status_code == 403 and bad.json() == {"error": "the webhook signature does not match"}
    assert sync_publication(pub)["seen"] == 2  # the same without hooks: polling

    # QA decides: approve the first (the reward), a bonus paid once though its first answer was lost
    decisions.approve(crowd.assignment)
    assert fake.state()["submissions"][p1["session_id"]]["status"] == "APPROVED"
    assert Payment.objects.get(kind="reward", assignment=crowd.assignment).status == "sent"
    fake.fail(r"/bulk-bonus-payments/\w+/pay/", status=502, after=True)  # paid, but the answer is lost
    with pytest.raises(CrowdServiceError, match="Prolific failed \\(502\\) to pay the bonus"):
        decisions.send_bonus(crowd.assignment, 25, "Thank you: your boxes agreed closely with the others'.")
    bonus = Payment.objects.get(kind="bonus")
    assert bonus.status == "failed" and bonus.pay_sent_at is not None and bonus.external_id
    decisions.retry_payment(bonus)  # looks, finds the bonus on the submission, never pays again
    decisions.retry_payment(bonus)
    bonus.refresh_from_db()
    state = fake.state()
    assert bonus.status == "sent" and bonus.note == "confirmed on the submission"
    assert state["bonuses"][bonus.external_id]["pay_calls"] == 1
    assert state["submissions"][p1["session_id"]]["bonus_payments"] == [25]
    assert bonus.fee_cents == 8  # the policy's 33.3 % of 25c

    # reject the second: Prolific's category and a message of 100 characters or more, checked before recording
    with pytest.raises(CrowdRequestError, match="at least 100 characters .* this one has 21"):
        decisions.reject(second, "Boxes were too large.")
    assert CrowdAssignment.objects.get(assignment=second).decision == ""  # nothing recorded, nothing sent
    decisions.reject(second, LONG_REASON, category="FAILED_INSTRUCTIONS")
    rejected = CrowdAssignment.objects.get(assignment=second)
    assert (rejected.decision, rejected.decision_state, rejected.rejection_category) == \
        ("rejected", "sent", "FAILED_INSTRUCTIONS")
    assert fake.state()["submissions"][p2["session_id"]]["status"] == "REJECTED"
    assert TOKEN not in json.dumps(list(Publication.objects.values("response", "last_error")), default=str)


# --- failures ----------------------------------------------------------------------------------------
FAILURES = [
    # (where, rule, the manager's message, studies left at Prolific)
    ("create", {"path": "/studies/", "status": 401},
     "Prolific refused the API token (401) to create the study: set PROLIFIC_TOKEN to a valid token of the "
     "workspace", 0),
    ("create", {"path": "/studies/", "status": 403},
     "Prolific forbids this token to create the study (403): You do not have permission to perform this action. "
     "(is the token from the workspace that owns the study?)", 0),
    ("publish", {"path": r"/studies/\w+/transition/", "status": 404},
     "Prolific has no such thing (404) to publish the study: Not found.", 1),
    ("create", {"path": "/studies/", "status": 429, "retry_after": 30},
     "Prolific is limiting requests (429) to create the study: nothing was done; try again in 30 s", 0),
    ("create", {"path": "/studies/", "status": 503},
     "Prolific failed (503) to create the study: Server error; it may or may not have been done, a retry looks "
     "it up first", 0),
    ("create", {"path": "/studies/", "timeout": 3, "after": True},
     "Prolific did not answer within 1 s to create the study: it may or may not have been done; a retry looks it "
     "up first", 1),
]


@pytest.mark.parametrize("where,rule,message,drafts", FAILURES, ids=["401", "403", "404", "429", "5xx", "timeout"])
def test_failure_is_shown_nothing_half_published_and_a_retry_publishes_once(admin_client, fake, where, rule,
                                                                             message, drafts):
    task = prolific_task()
    _, digest = dry_run(admin_client, task)
    fake.fail(**rule)
    res = publish(admin_client, task, digest)
    task.refresh_from_db()
    assert f"{task}: {message}" in messages_of(res)
    pub = Publication.objects.get()
    assert (pub.status, pub.external_id, pub.last_error) == ("failed", "", message)
    assert task.status == "draft" and not CrowdAssignment.objects.exists()
    studies = fake.studies()
    assert len(studies) == drafts and all(s["status"] == "UNPUBLISHED" for s in studies)  # none on offer
    # the retry (the same page, a fresh dry run): one study, published once
    html, digest = dry_run(admin_client, task)
    assert "1 of 1 task(s)" in html
    res = publish(admin_client, task, digest)
    assert "published 1 task(s) on prolific: their start links are below" in messages_of(res)
    [study] = fake.studies()
    pub.refresh_from_db()
    assert study["status"] == "ACTIVE" and pub.external_id == study["id"] and pub.status == "published"
    assert pub.response["found_existing"] is bool(drafts)
    assert sum(c["method"] == "POST" and c["path"] == "/studies/" for c in fake.state()["calls"]) == \
        (2 if where == "create" and "after" not in rule else 1)


def test_a_429_that_asks_no_longer_than_allowed_is_waited_for(admin_client, fake):
    task = prolific_task()
    _, digest = dry_run(admin_client, task)
    fake.fail(path="/studies/", status=429, retry_after=0)
    publish(admin_client, task, digest)
    assert Publication.objects.get().status == "published" and len(fake.studies()) == 1


def test_a_refused_pay_call_is_safe_to_repeat_and_pays_once(fake):
    task = prolific_task(wanted=1)
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "prolific", "--confirm",
                 _digest(task))
    pub = Publication.objects.get()
    a = _submitted_participant(fake, pub, "5f1e000000000000000000aa")
    decisions.approve(a)
    fake.fail(r"/bulk-bonus-payments/\w+/pay/", status=429, retry_after=60)  # refused: nothing was paid
    with pytest.raises(CrowdServiceError, match="try again in 60 s"):
        decisions.send_bonus(a, 40, "Thank you.")
    bonus = Payment.objects.get(kind="bonus")
    assert bonus.status == "failed" and bonus.pay_sent_at is None
    decisions.retry_payment(bonus)
    bonus.refresh_from_db()
    state = fake.state()
    assert bonus.status == "sent" and state["bonuses"][bonus.external_id]["pay_calls"] == 1
    assert len(state["bonuses"]) == 1  # set up once, its id kept


def test_no_fee_rate_or_no_token_refuses_before_any_row(admin_client, fake, settings):
    task = prolific_task(fee=None)
    html, digest = dry_run(admin_client, task)
    assert "set Prolific&#x27;s service fee in the crowd policy" in html
    res = publish(admin_client, task, digest)
    assert any(m.startswith("nothing was published: set Prolific's service fee") for m in messages_of(res))
    CrowdPolicy.objects.filter(project=task.scene.project).update(prolific_fee_rate=0.333)
    settings.PROLIFIC_TOKEN = ""
    res = publish(admin_client, task, dry_run(admin_client, task)[1])
    assert "nothing was published: no Prolific API token: set PROLIFIC_TOKEN in the server's environment " \
           "(Prolific > API tokens)" in messages_of(res)
    assert Publication.objects.count() == 0 and fake.studies() == []


def test_publish_tasks_command_publishes_only_the_plan_its_dry_run_showed(fake, capsys):
    task = prolific_task()
    name = task.scene.project.name
    call_command("publish_tasks", "--project", name, "--backend", "prolific")
    out = capsys.readouterr().out
    assert "dry run: 1 of 1 task(s)" in out and "Prolific service fee 33.3 %" in out
    digest = re.search(r"--confirm (\w+)", out).group(1)
    assert fake.studies() == []
    call_command("publish_tasks", "--project", name, "--backend", "prolific", "--confirm", digest)
    assert "published" in capsys.readouterr().out and len(fake.studies()) == 1
    call_command("publish_tasks", "--project", name, "--backend", "prolific", "--confirm", digest)
    assert len(fake.studies()) == 1  # again: nothing more
    task2 = make_task(name="prolific-nofee")
    with pytest.raises(CommandError, match="nothing was published: set Prolific's service fee"):
        call_command("publish_tasks", "--project", task2.scene.project.name, "--backend", "prolific",
                     "--confirm", _digest(task2))


def test_returned_and_retaken_keeps_one_assignment(fake, client):
    task = prolific_task()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "prolific", "--confirm",
                 _digest(task))
    pub = Publication.objects.get()
    first = fake.participant(pub.external_id, "5f1e000000000000000000bb")
    start(client, first["url"])
    # the participant returns the study on Prolific and takes it again: a new session id
    retaken = first["url"].replace(first["session_id"], "5f1e0000000000000000cccc")
    assert start(client, retaken).status_code == 302
    crowd = CrowdAssignment.objects.get()
    assert crowd.external_id == "5f1e0000000000000000cccc" and Assignment.objects.count() == 1
    other_study = first["url"].replace(pub.external_id, "0" * 24)
    refused = start(client, other_study)
    assert refused.status_code == 403 and b"does not belong to that Prolific study" in refused.content


def _digest(task) -> str:
    from workers.actions.publishing import plan_publication

    return plan_publication(task.scene.project, "prolific").digest()


def _submitted_participant(fake, pub, pid) -> Assignment:
    from django.test import Client

    p = fake.participant(pub.external_id, pid)
    start(Client(), p["url"])
    a = CrowdAssignment.objects.get(external_id=p["session_id"]).assignment
    result = submit(a)
    requests.get(result["redirect_url"], headers={"X-Fake-Participant": pid}, timeout=5)
    return a


def test_hooks_need_the_secret_and_a_fresh_timestamp(client, fake, settings):
    body = json.dumps({"event_type": "submission.status.change", "resource_id": "x"})
    from workers.actions.webhooks import signature

    old = client.post(reverse("workers:prolific_hook"), data=body, content_type="application/json",
                      headers={"X-Prolific-Request-Signature": signature(HOOK_SECRET, "1000", body.encode()),
                               "X-Prolific-Request-Timestamp": "1000"})
    assert old.status_code == 403 and "old: refused" in old.json()["error"]
    settings.PROLIFIC_WEBHOOK_SECRET = ""
    none = client.post(reverse("workers:prolific_hook"), data=body, content_type="application/json")
    assert none.status_code == 403 and "not configured" in none.json()["error"]


def test_unknown_error_types_are_never_swallowed(fake):
    from workers.backends.prolific import ProlificBackend, ProlificClient

    backend = ProlificBackend(ProlificClient(token=TOKEN, base_url=f"{fake.base}/api/v1", retries=0))
    with pytest.raises(CrowdError, match="Prolific has no such thing \\(404\\) to read the submission"):
        backend.submission("f" * 24)
    assert "fake-prolific" not in repr(backend.client)


def test_expire_stops_the_study_and_a_stopped_study_takes_nobody(admin_client, client, fake):
    task = prolific_task()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "prolific", "--confirm",
                 _digest(task))
    pub = Publication.objects.get()
    p1 = fake.participant(pub.external_id, "5f1e000000000000000000dd")
    admin_client.post(reverse("admin:workers_publication_changelist"),
                      {"action": "expire", "_selected_action": [pub.pk]}, follow=True)
    pub.refresh_from_db()
    assert pub.status == "expired" and fake.studies()[0]["status"] == "COMPLETED"
    late = start(client, p1["url"])
    assert late.status_code == 403 and b"no longer offered" in late.content and not Assignment.objects.exists()


def test_sync_reads_every_page_and_leaves_unfinished_submissions_out(fake, monkeypatch):
    from workers.backends import prolific

    task = prolific_task(wanted=3)
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "prolific", "--confirm",
                 _digest(task))
    pub = Publication.objects.get()
    done = [_submitted_participant(fake, pub, f"5f1e0000000000000000000{i}") for i in (1, 2)]
    fake.participant(pub.external_id, "5f1e00000000000000000003")  # started, not finished
    monkeypatch.setattr(prolific, "PAGE_SIZE", 1)
    rows = prolific.ProlificBackend().assignments(pub.external_id)
    assert sorted(r.worker_id for r in rows) == ["5f1e00000000000000000001", "5f1e00000000000000000002"]
    assert {r.status for r in rows} == {"Submitted"}
    assert sync_publication(pub)["seen"] == 2 and Assignment.objects.count() == len(done)
    assert sum(c["path"] == "/submissions/" for c in fake.state()["calls"]) == 6  # 3 pages of 1, twice


def test_the_qa_policy_approves_with_a_bonus_and_rejects_with_the_policys_category(fake):
    from workers.actions.policy import apply_policy_to_submitted

    task = prolific_task()
    call_command("publish_tasks", "--project", task.scene.project.name, "--backend", "prolific", "--confirm",
                 _digest(task))
    pub = Publication.objects.get()
    good = _submitted_participant(fake, pub, "5f1e000000000000000000e1")
    poor = _submitted_participant(fake, pub, "5f1e000000000000000000e2")
    Assignment.objects.filter(pk=good.pk).update(agreement_iou=0.9, gold_iou=0.9, gold_recall=1.0)
    Assignment.objects.filter(pk=poor.pk).update(agreement_iou=0.1, gold_iou=0.2, gold_recall=0.0)
    summary = apply_policy_to_submitted(project=task.scene.project)
    assert (summary["approve"], summary["reject"], summary["bonus"], summary["errors"]) == (1, 1, 1, [])
    assert apply_policy_to_submitted(project=task.scene.project)["approve"] == 0  # decided: nothing again
    state = fake.state()
    subs = {s["participant_id"]: s for s in state["submissions"].values()}
    assert subs["5f1e000000000000000000e1"]["status"] == "APPROVED"
    assert subs["5f1e000000000000000000e1"]["bonus_payments"] == [25]
    assert [b["pay_calls"] for b in state["bonuses"].values()] == [1]
    assert subs["5f1e000000000000000000e2"]["status"] == "REJECTED"
    rejected = CrowdAssignment.objects.get(assignment=poor)
    assert rejected.rejection_category == "LOW_EFFORT" and len(rejected.feedback) >= 100
