"""MTurkBackend against botocore's Stubber (AWS's own MTurk service model checks every call):
publishing, a retried publish, paginated sync, approve, reject, bonus, and service errors."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from botocore.stub import ANY

from tasks.models import Assignment
from tests.platform.test_crowd_fixtures import (  # noqa: F401
    ENDPOINT,
    SITE,
    crowd_settings,
    hit,
    make_task,
    remote_assignment,
    stubbed,
)
from workers.actions import decisions
from workers.actions.publishing import publish_project, publish_task
from workers.actions.sync import sync_publication
from workers.backends.base import PublishSpec
from workers.backends.mturk import EXTERNAL_QUESTION_NS, MTurkBackend, external_question, make_client
from workers.errors import CrowdConfigError, CrowdRequestError, CrowdServiceError, CrowdUnavailable
from workers.models import CrowdAssignment, CrowdPolicy, Payment, Publication, Worker

pytestmark = pytest.mark.django_db
HIT_ID = "3AQN9REUTFGXCRWFMS2Q7QA2SRUDYF"


def backend(client, sleeps=None):
    return MTurkBackend(client, sandbox=True, retries=2, backoff_s=0.5,
                        sleep=(sleeps.append if sleeps is not None else (lambda s: None)))


def capture(client, operation):
    """The parameters of every call of ``operation`` (as sent, after validation)."""
    seen = []
    client.meta.events.register(f"provide-client-params.mturk.{operation}",
                                lambda params, **kw: seen.append(dict(params)))
    return seen


def published(task, hit_id=HIT_ID, reward=50) -> Publication:
    return Publication.objects.create(task=task, backend="mturk", sandbox=True, request_token=f"sane-tok-{task.pk}",
                                      external_id=hit_id, status=Publication.Status.PUBLISHED, reward_cents=reward,
                                      fee_cents=10, max_assignments=2, assignment_duration_s=3600, lifetime_s=86400)


def crowd_assignment(pub, assignment_id, worker_id, status=Assignment.Status.SUBMITTED) -> Assignment:
    worker, _ = Worker.objects.get_or_create(backend="mturk", external_id=worker_id)
    a = Assignment.objects.create(task=pub.task, annotator=worker.annotator, status=status)
    CrowdAssignment.objects.create(assignment=a, publication=pub, external_id=assignment_id,
                                   submit_to="https://workersandbox.mturk.com")
    return a


# --- publishing --------------------------------------------------------------------------------
def test_external_question_xml():
    xml = external_question("https://sane.example.org/crowd/mturk/abc/?a=1&b=2")
    assert xml == (f'<ExternalQuestion xmlns="{EXTERNAL_QUESTION_NS}">'
                   "<ExternalURL>https://sane.example.org/crowd/mturk/abc/?a=1&amp;b=2</ExternalURL>"
                   "<FrameHeight>0</FrameHeight></ExternalQuestion>")
    with pytest.raises(CrowdConfigError, match="HTTPS"):
        external_question("http://sane.example.org/crowd/mturk/abc/")


def test_backend_publish_sends_every_parameter(stubbed):
    client, stub = stubbed
    spec = PublishSpec(title="Boxes", description="Draw boxes", keywords="lidar", reward_cents=75, max_assignments=3,
                       assignment_duration_s=3600, lifetime_s=7 * 86400, auto_approval_delay_s=3 * 86400,
                       start_url="https://sane.example.org/crowd/mturk/slug1/", request_token="sane-slug1",
                       annotation="sane:slug1",
                       qualification_requirements=[{"QualificationTypeId": "000000000000000000L0",
                                                    "Comparator": "GreaterThanOrEqualTo", "IntegerValues": [95]}])
    stub.add_response("create_hit", {"HIT": hit(annotation="sane:slug1", max_assignments=3)}, expected_params={
        "MaxAssignments": 3, "AutoApprovalDelayInSeconds": 259200, "LifetimeInSeconds": 604800,
        "AssignmentDurationInSeconds": 3600, "Reward": "0.75", "Title": "Boxes", "Keywords": "lidar",
        "Description": "Draw boxes", "Question": external_question("https://sane.example.org/crowd/mturk/slug1/"),
        "RequesterAnnotation": "sane:slug1", "UniqueRequestToken": "sane-slug1",
        "QualificationRequirements": [{"QualificationTypeId": "000000000000000000L0",
                                       "Comparator": "GreaterThanOrEqualTo", "IntegerValues": [95]}]})
    result = backend(client).publish(spec)
    assert result.external_id == HIT_ID and not result.found_existing
    assert result.preview_url.startswith("https://workersandbox.mturk.com/mturk/preview?groupId=")


def test_publish_task_records_the_hit(stubbed, crowd_settings):
    client, stub = stubbed
    task = make_task(wanted=3, reward_cents=60)
    CrowdPolicy.objects.create(project=task.scene.project, reward_cents=80, assignment_duration_s=1800)
    sent = capture(client, "CreateHIT")
    stub.add_response("create_hit", {"HIT": hit(max_assignments=3)}, expected_params={
        "MaxAssignments": 3, "AutoApprovalDelayInSeconds": ANY, "LifetimeInSeconds": ANY,
        "AssignmentDurationInSeconds": 1800, "Reward": "0.80", "Title": ANY, "Keywords": ANY, "Description": ANY,
        "Question": ANY, "RequesterAnnotation": ANY, "UniqueRequestToken": ANY, "QualificationRequirements": ANY})
    pub = publish_task(task, backend(client))
    assert pub.status == Publication.Status.PUBLISHED and pub.external_id == HIT_ID
    assert pub.start_url == f"{SITE}/crowd/mturk/{pub.slug}/"
    assert sent[0]["UniqueRequestToken"] == pub.request_token
    assert sent[0]["RequesterAnnotation"] == f"sane:{pub.slug}"
    assert f"<ExternalURL>{pub.start_url}</ExternalURL><FrameHeight>0</FrameHeight>" in sent[0]["Question"]
    assert pub.fee_cents == 16  # MTurk's 20 % of 80 cents
    task.refresh_from_db()
    assert task.status == "published"
    # publishing again: the row is there, no call is made (the Stubber would refuse an unexpected one)
    assert publish_task(task, backend(client)).pk == pub.pk
    assert Publication.objects.count() == 1


def test_publish_refuses_http_site_before_any_call(stubbed, settings):
    client, _ = stubbed
    settings.SITE_URL = "http://127.0.0.1:8000"
    task = make_task()
    with pytest.raises(CrowdConfigError, match="SANE_SITE_URL"):
        publish_task(task, backend(client))
    pub = Publication.objects.get()
    assert pub.status == Publication.Status.FAILED and "HTTPS" in pub.last_error


def test_retried_publish_reuses_the_token_and_finds_the_hit(stubbed, crowd_settings):
    """ServiceFault on every try; the retry (same token) meets MTurk's duplicate-token error and looks it up."""
    client, stub = stubbed
    task = make_task()
    sent = capture(client, "CreateHIT")
    sleeps: list[float] = []
    for _ in range(3):  # the first try and two bounded retries
        stub.add_client_error("create_hit", "ServiceFault", "Internal error", http_status_code=500)
    with pytest.raises(CrowdServiceError, match="failed 3 times"):
        publish_task(task, backend(client, sleeps))
    assert sleeps == [0.5, 1.0]  # exponential back-off between tries
    pub = Publication.objects.get()
    assert pub.status == Publication.Status.FAILED and pub.attempts == 1 and "ServiceFault" in pub.last_error
    # the second publish: an earlier attempt may have landed, so MTurk's HIT list is searched first
    stub.add_response("list_hits", {"NumResults": 1, "HITs": [hit("3ZZZZZZZZZZZZZZZZZZZZZZZZZZZZZ", "sane:other")]},
                      expected_params={"MaxResults": 100})
    stub.add_client_error("create_hit", "RequestError",
                          f"The HIT with ID `{HIT_ID}` already exists. (1714567890123)",
                          modeled_fields={"TurkErrorCode": "AWS.MechanicalTurk.HitAlreadyExists"})
    stub.add_response("get_hit", {"HIT": hit(annotation=f"sane:{pub.slug}")}, expected_params={"HITId": HIT_ID})
    pub = publish_task(task, backend(client))
    assert pub.status == Publication.Status.PUBLISHED and pub.external_id == HIT_ID
    assert pub.response["found_existing"] is True and pub.attempts == 2
    assert {p["UniqueRequestToken"] for p in sent} == {pub.request_token} and len(sent) == 4


def test_retry_after_a_failed_publish_sends_the_current_site_url(stubbed, settings):
    """The first try ran with a wrong SANE_SITE_URL (refused before any call); once it is corrected,
    the retry sends (and stores) the corrected address, with the same slug and request token."""
    client, stub = stubbed
    settings.SITE_URL = "http://127.0.0.1:8000"
    task = make_task()
    with pytest.raises(CrowdConfigError, match="SANE_SITE_URL"):
        publish_task(task, backend(client))
    first = Publication.objects.get()
    assert first.status == Publication.Status.FAILED and first.start_url.startswith("http://127.0.0.1:8000/")
    settings.SITE_URL = SITE
    sent = capture(client, "CreateHIT")
    stub.add_response("list_hits", {"NumResults": 0, "HITs": []}, expected_params={"MaxResults": 100})
    stub.add_response("create_hit", {"HIT": hit(annotation=f"sane:{first.slug}")}, expected_params={
        "MaxAssignments": ANY, "AutoApprovalDelayInSeconds": ANY, "LifetimeInSeconds": ANY,
        "AssignmentDurationInSeconds": ANY, "Reward": ANY, "Title": ANY, "Keywords": ANY, "Description": ANY,
        "Question": ANY, "RequesterAnnotation": ANY, "UniqueRequestToken": ANY, "QualificationRequirements": ANY})
    pub = publish_task(task, backend(client))
    assert pub.status == Publication.Status.PUBLISHED and pub.slug == first.slug
    assert pub.start_url == f"{SITE}/crowd/mturk/{first.slug}/"
    assert f"<ExternalURL>{pub.start_url}</ExternalURL>" in sent[0]["Question"]
    assert "127.0.0.1" not in sent[0]["Question"] and sent[0]["UniqueRequestToken"] == first.request_token
    assert Publication.objects.get().start_url == pub.start_url


def spec(**kw) -> PublishSpec:
    base = dict(title="Boxes", description="Draw boxes", keywords="", reward_cents=50, max_assignments=2,
                assignment_duration_s=3600, lifetime_s=86400, auto_approval_delay_s=86400,
                start_url="https://sane.example.org/crowd/mturk/s1/", request_token="sane-s1", annotation="sane:s1")
    return PublishSpec(**{**base, **kw})


def test_duplicate_token_without_id_is_found_over_pages(stubbed):
    client, stub = stubbed
    stub.add_client_error("create_hit", "RequestError", "The idempotency token has already been processed.")
    stub.add_response("list_hits", {"NextToken": "page2", "NumResults": 1,
                                    "HITs": [hit("3YYYYYYYYYYYYYYYYYYYYYYYYYYYYY", "sane:other")]},
                      expected_params={"MaxResults": 100})
    stub.add_response("list_hits", {"NumResults": 1, "HITs": [hit(annotation="sane:s1")]},
                      expected_params={"MaxResults": 100, "NextToken": "page2"})
    result = backend(client).publish(spec())
    assert result.external_id == HIT_ID and result.found_existing


def test_duplicate_token_and_no_such_hit_is_an_error(stubbed):
    client, stub = stubbed
    stub.add_client_error("create_hit", "RequestError", "The idempotency token has already been processed.")
    stub.add_response("list_hits", {"NumResults": 0, "HITs": []}, expected_params={"MaxResults": 100})
    with pytest.raises(CrowdRequestError, match="no HIT carries 'sane:s1'"):
        backend(client).publish(spec())


def test_request_error_is_surfaced_with_the_service_message(stubbed, crowd_settings):
    client, stub = stubbed
    task = make_task()
    stub.add_client_error("create_hit", "RequestError", "Reward must be at least $0.01",
                          modeled_fields={"TurkErrorCode": "AWS.ParameterOutOfRange"})
    result = publish_project(task.scene.project, "mturk", sandbox=True, backend=backend(client))
    assert not result.published
    [(failed, message)] = result.errors
    assert failed == task and "MTurk refused CreateHIT" in message and "Reward must be at least" in message
    assert "AWS.ParameterOutOfRange" in message
    assert Publication.objects.get().status == Publication.Status.FAILED


def test_unreachable_endpoint_is_reported(settings, crowd_settings):
    settings.MTURK_ENDPOINT_URL = "http://127.0.0.1:9"  # nothing listens: like the closed service
    settings.AWS_ACCESS_KEY_ID, settings.AWS_SECRET_ACCESS_KEY = "x", "y"
    client = make_client(sandbox=True)
    assert client.meta.endpoint_url == "http://127.0.0.1:9"
    b = MTurkBackend(client, retries=0)
    with pytest.raises(CrowdUnavailable, match="unreachable.*MTURK_ENDPOINT_URL"):
        b.assignments(HIT_ID)


def test_make_client_endpoints(settings):
    settings.MTURK_ENDPOINT_URL = ""
    settings.AWS_ACCESS_KEY_ID, settings.AWS_SECRET_ACCESS_KEY = "", ""
    assert make_client(sandbox=True).meta.endpoint_url == "https://mturk-requester-sandbox.us-east-1.amazonaws.com"
    assert make_client(sandbox=False).meta.endpoint_url == "https://mturk-requester.us-east-1.amazonaws.com"


def test_missing_credentials_are_a_clear_error(settings, monkeypatch):
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_PROFILE", "AWS_SHARED_CREDENTIALS_FILE"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("AWS_CONFIG_FILE", "/nonexistent")
    monkeypatch.setenv("AWS_SHARED_CREDENTIALS_FILE", "/nonexistent")
    monkeypatch.setenv("AWS_EC2_METADATA_DISABLED", "true")
    settings.MTURK_ENDPOINT_URL = "http://127.0.0.1:9"
    settings.AWS_ACCESS_KEY_ID, settings.AWS_SECRET_ACCESS_KEY = "", ""
    with pytest.raises(CrowdConfigError, match="no AWS credentials"):
        MTurkBackend(make_client(sandbox=True), retries=0).assignments(HIT_ID)


def test_expire(stubbed):
    client, stub = stubbed
    stub.add_response("update_expiration_for_hit", {},
                      expected_params={"HITId": HIT_ID, "ExpireAt": datetime(2015, 1, 1, tzinfo=UTC)})
    backend(client).expire(HIT_ID)


# --- sync --------------------------------------------------------------------------------------
def test_paginated_sync_records_states_and_is_idempotent(stubbed):
    client, stub = stubbed
    pub = published(make_task())
    mine = crowd_assignment(pub, "A1", "W1")

    def pages():
        base = {"HITId": HIT_ID, "MaxResults": 100, "AssignmentStatuses": ["Submitted", "Approved", "Rejected"]}
        stub.add_response("list_assignments_for_hit", {
            "NextToken": "tok2", "NumResults": 2,
            "Assignments": [remote_assignment("A1", "W1", HIT_ID), remote_assignment("A2", "W2", HIT_ID, "Approved")]},
            expected_params=base)
        stub.add_response("list_assignments_for_hit", {
            "NumResults": 1, "Assignments": [remote_assignment("A3", "W3", HIT_ID, "Rejected")]},
            expected_params={**base, "NextToken": "tok2"})

    pages()
    summary = sync_publication(pub, backend(client))
    assert summary["seen"] == 3 and summary["created"] == 2 and summary["decided_remotely"] == 2
    assert CrowdAssignment.objects.get(external_id="A1").remote_status == "Submitted"
    a2 = CrowdAssignment.objects.get(external_id="A2")
    assert a2.decision == "approved" and a2.assignment.status == "approved"  # MTurk's auto-approval, recorded
    reward = Payment.objects.get(assignment=a2.assignment)
    assert reward.status == "sent" and reward.amount_cents == 50 and reward.attempts == 0  # no call was made
    assert CrowdAssignment.objects.get(external_id="A3").assignment.status == "rejected"
    mine.refresh_from_db()
    assert mine.status == "submitted"
    pages()
    again = sync_publication(pub, backend(client))
    assert again["created"] == 0 and again["decided_remotely"] == 0
    assert CrowdAssignment.objects.count() == 3 and Payment.objects.count() == 1


# --- approve, reject, bonus --------------------------------------------------------------------
def test_approve_pays_once(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    stub.add_response("approve_assignment", {}, expected_params={"AssignmentId": "A1", "RequesterFeedback": "Good"})
    payment = decisions.approve(a, "Good", by="test", backend=backend(client))
    assert payment.status == "sent" and payment.kind == "reward" and payment.amount_cents == 50
    assert payment.key == f"reward-{a.pk}" and payment.attempts == 1
    a.refresh_from_db()
    assert a.status == "approved" and a.crowd.decision_state == "sent"
    assert decisions.approve(a, "Good", backend=backend(client)).pk == payment.pk  # no second call
    assert Payment.objects.count() == 1


def test_approve_after_a_lost_answer_confirms_with_the_service(stubbed):
    """The first approval reached MTurk but our answer was lost: MTurk refuses the second, we look it up."""
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    stub.add_client_error("approve_assignment", "RequestError",
                          "This operation can be called with a status of: Submitted (1714567890123)")
    stub.add_response("get_assignment", {"Assignment": remote_assignment("A1", "W1", HIT_ID, "Approved"),
                                         "HIT": hit()}, expected_params={"AssignmentId": "A1"})
    assert decisions.approve(a, backend=backend(client)).status == "sent"


def test_refused_approval_is_recorded_and_raised(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    stub.add_client_error("approve_assignment", "RequestError",
                          "This operation can be called with a status of: Submitted (1714567890123)")
    stub.add_response("get_assignment", {"Assignment": remote_assignment("A1", "W1", HIT_ID, "Rejected"),
                                         "HIT": hit()}, expected_params={"AssignmentId": "A1"})
    with pytest.raises(CrowdRequestError, match="MTurk refused ApproveAssignment.*status of: Submitted"):
        decisions.approve(a, backend=backend(client))
    payment = Payment.objects.get()
    assert payment.status == "failed" and "Submitted" in payment.last_error
    a.refresh_from_db()
    assert a.status == "submitted" and a.crowd.decision_state == "failed"


def test_service_fault_is_retried_then_succeeds(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    sleeps: list[float] = []
    stub.add_client_error("approve_assignment", "ServiceFault", "try again", http_status_code=500)
    stub.add_response("approve_assignment", {}, expected_params={"AssignmentId": "A1"})
    assert decisions.approve(a, backend=backend(client, sleeps)).status == "sent"
    assert sleeps == [0.5]


def test_reject_needs_feedback(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    with pytest.raises(CrowdRequestError, match="feedback"):
        decisions.reject(a, "  ", backend=backend(client))
    with pytest.raises(CrowdRequestError, match="feedback"):
        backend(client).reject("A1", "")
    stub.add_response("reject_assignment", {},
                      expected_params={"AssignmentId": "A1", "RequesterFeedback": "Boxes missing on frame 2"})
    crowd = decisions.reject(a, "Boxes missing on frame 2", backend=backend(client))
    assert crowd.decision == "rejected" and crowd.decision_state == "sent" and crowd.feedback.startswith("Boxes")
    a.refresh_from_db()
    assert a.status == "rejected" and not Payment.objects.exists()
    decisions.reject(a, "again", backend=backend(client))  # no second call
    with pytest.raises(Exception, match="already rejected"):
        decisions.approve(a, backend=backend(client))


def test_bonus_has_a_unique_token_and_pays_once(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1", status=Assignment.Status.APPROVED)
    stub.add_response("send_bonus", {}, expected_params={
        "WorkerId": "W1", "BonusAmount": "0.25", "AssignmentId": "A1", "Reason": "High agreement",
        "UniqueRequestToken": f"bonus-{a.pk}-agreement"})
    payment = decisions.send_bonus(a, 25, "High agreement", label="agreement", backend=backend(client))
    assert payment.status == "sent" and payment.kind == "bonus" and payment.fee_cents == 5
    assert decisions.send_bonus(a, 25, "High agreement", label="agreement", backend=backend(client)).pk == payment.pk
    assert Payment.objects.count() == 1


def test_bonus_service_fault_is_bounded_recorded_and_retried_with_the_same_token(stubbed):
    client, stub = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1", status=Assignment.Status.APPROVED)
    tokens = capture(client, "SendBonus")
    for _ in range(3):
        stub.add_client_error("send_bonus", "ServiceFault", "Internal error", http_status_code=500)
    with pytest.raises(CrowdServiceError):
        decisions.send_bonus(a, 30, "Thanks", label="agreement", backend=backend(client))
    payment = Payment.objects.get()
    assert payment.status == "failed" and payment.attempts == 1 and "ServiceFault" in payment.last_error
    # the retry: MTurk had in fact paid it and says the token was processed -> confirmed, not paid twice
    stub.add_client_error("send_bonus", "RequestError",
                          f'The idempotency token "bonus-{a.pk}-agreement" has already been processed. (1714567890123)')
    payment = decisions.retry_payment(payment, backend=backend(client))
    assert payment.status == "sent" and payment.attempts == 2
    assert {t["UniqueRequestToken"] for t in tokens} == {f"bonus-{a.pk}-agreement"} and len(tokens) == 4


def test_bonus_only_for_approved_work(stubbed):
    client, _ = stubbed
    a = crowd_assignment(published(make_task()), "A1", "W1")
    with pytest.raises(Exception, match="only approved work"):
        decisions.send_bonus(a, 10, "x", backend=backend(client))
    assert not Payment.objects.exists()
