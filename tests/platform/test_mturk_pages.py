"""MTurk's external question page: preview (cannot write), accept, framing by MTurk only, submit."""

from __future__ import annotations

from urllib.parse import urlencode

import pytest

from tasks.actions.annotators import set_blocked
from tasks.models import Assignment
from tests.platform.test_crowd_fixtures import REFERENCE, crowd_settings, make_task, same_page  # noqa: F401
from workers import links
from workers.actions.submission import on_assignment_submitted
from workers.models import CrowdAssignment, Publication, Worker, worker_of

pytestmark = pytest.mark.django_db
HIT_ID = "3AQN9REUTFGXCRWFMS2Q7QA2SRUDYF"
SANDBOX = "https://workersandbox.mturk.com"


@pytest.fixture
def pub(crowd_settings):
    task = make_task()
    return Publication.objects.create(task=task, backend="mturk", sandbox=True, request_token="sane-tok",
                                      external_id=HIT_ID, status=Publication.Status.PUBLISHED, reward_cents=50,
                                      max_assignments=2, assignment_duration_s=3600, lifetime_s=86400,
                                      start_url="https://sane.example.org/x")


def url(pub, **params) -> str:
    return f"/crowd/mturk/{pub.slug}/?" + urlencode(params)


def accepted(pub, assignment="A1", worker="W1", submit_to=SANDBOX, hit=HIT_ID) -> dict:
    return {"assignmentId": assignment, "hitId": hit, "workerId": worker, "turkSubmitTo": submit_to}


def assert_framed_by_mturk_only(response):
    assert "X-Frame-Options" not in response.headers
    csp = response.headers["Content-Security-Policy"]
    assert csp.startswith("frame-ancestors ")
    assert set(csp.split()[1:]) == {"https://www.mturk.com", "https://worker.mturk.com", SANDBOX}


def reference_digits_absent(content: bytes):
    text = content.decode()
    for value in REFERENCE.values():
        assert f"{value}" not in text and f"{value:.2f}" not in text


def test_preview_is_read_only(client, pub):
    res = client.get(url(pub, assignmentId="ASSIGNMENT_ID_NOT_AVAILABLE", hitId=HIT_ID))
    assert res.status_code == 200
    html = res.content.decode()
    assert 'id="mturk-preview"' in html and "<form" not in html
    assert "/annotate/" not in html and "/crowd/a/" not in html
    assert not Worker.objects.exists() and not Assignment.objects.exists()
    assert_framed_by_mturk_only(res)
    reference_digits_absent(res.content)
    # nothing on this page writes: no other method is accepted, and a bare visit is a preview too
    assert client.post(url(pub, **accepted(pub))).status_code == 405
    assert client.get(f"/crowd/mturk/{pub.slug}/").status_code == 200
    assert not Assignment.objects.exists()


def test_accept_makes_one_assignment_and_opens_the_tool(client, pub):
    res = client.get(url(pub, **accepted(pub)))
    assert res.status_code == 302
    assert_framed_by_mturk_only(res)
    signed = res["Location"].rstrip("/").rsplit("/", 1)[-1]
    assignment = links.assignment_from_link(signed)
    assert worker_of(assignment).backend == "mturk" and worker_of(assignment).external_id == "W1"
    crowd = assignment.crowd
    assert crowd.external_id == "A1" and crowd.submit_to == SANDBOX and crowd.publication == pub
    # MTurk reloads the frame: the same assignment, nothing new
    again = client.get(url(pub, **accepted(pub)))
    assert same_page(again["Location"], res["Location"])
    assert Assignment.objects.count() == 1 and CrowdAssignment.objects.count() == 1


def test_an_assignment_id_is_bound_to_its_worker(client, pub):
    client.get(url(pub, **accepted(pub, worker="W1")))
    res = client.get(url(pub, **accepted(pub, worker="W2")))
    assert res.status_code == 403 and b"another worker" in res.content
    assert "/annotate/" not in res.content.decode()
    assert not Assignment.objects.filter(annotator__worker__external_id="W2").exists()


@pytest.mark.parametrize("change, expected", [
    ({"hit": "3ZZZZZZZZZZZZZZZZZZZZZZZZZZZZZ"}, b"another HIT"),
    ({"submit_to": "https://evil.example.org"}, b"not an MTurk site"),
    ({"submit_to": "https://www.mturk.com/elsewhere"}, b"not an MTurk site"),
    ({"worker": ""}, b"did not say"),
])
def test_bad_parameters_are_refused(client, pub, change, expected):
    params = accepted(pub, **change)
    if change.get("hit"):
        expected = b"does not belong to that HIT"
    res = client.get(url(pub, **params))
    assert res.status_code == 403 and expected in res.content
    assert not Assignment.objects.exists()


def test_blocked_worker_is_refused(client, pub):
    set_blocked([Worker.objects.create(backend="mturk", external_id="W1").annotator_id], True)
    res = client.get(url(pub, **accepted(pub)))
    assert res.status_code == 403 and not Assignment.objects.exists()


def test_expired_hit_is_refused_but_previews(client, pub):
    Publication.objects.filter(pk=pub.pk).update(status=Publication.Status.EXPIRED)
    assert client.get(url(pub, **accepted(pub))).status_code == 403
    assert client.get(url(pub, assignmentId="ASSIGNMENT_ID_NOT_AVAILABLE")).status_code == 200


def test_returned_hit_accepted_again_voids_the_old_assignment(client, pub):
    client.get(url(pub, **accepted(pub, assignment="A1")))
    client.get(url(pub, **accepted(pub, assignment="A2")))
    old, new = (CrowdAssignment.objects.get(external_id=x).assignment for x in ("A1", "A2"))
    assert old.status == "expired" and new.status == "assigned" and old.annotator == new.annotator


def test_submit_posts_to_turk_submit_to(client, pub):
    res = client.get(url(pub, **accepted(pub)))
    assignment = links.assignment_from_link(res["Location"].rstrip("/").rsplit("/", 1)[-1])
    submit_page = links.mturk_submit_path(assignment)
    early = client.get(submit_page)
    assert early.status_code == 409 and b"externalSubmit" not in early.content
    # what the annotation submit action does: save on our side, then tell the crowd side
    Assignment.objects.filter(pk=assignment.pk).update(status=Assignment.Status.SUBMITTED)
    answer = on_assignment_submitted(assignment)
    assert answer["backend"] == "mturk"
    assert answer["post_to"] == f"{SANDBOX}/mturk/externalSubmit"
    assert answer["fields"]["assignmentId"] == "A1" and same_page(answer["next_url"], submit_page)
    page = client.get(answer["next_url"])
    assert page.status_code == 200
    html = page.content.decode()
    assert f'action="{SANDBOX}/mturk/externalSubmit"' in html
    assert '<input type="hidden" name="assignmentId" value="A1">' in html
    assert_framed_by_mturk_only(page)
    # MTurk reloading the page after submission goes to the submit page, not back into the tool
    back = client.get(url(pub, **accepted(pub)))
    assert same_page(back["Location"], submit_page)


def test_other_pages_may_not_be_framed(client, pub, crowd_settings):
    builtin = Publication.objects.create(task=pub.task, backend="builtin", request_token="sane-b",
                                         external_id="sane-b", status=Publication.Status.PUBLISHED, reward_cents=50,
                                         max_assignments=2, assignment_duration_s=3600, lifetime_s=86400)
    res = client.get(f"/crowd/start/{builtin.slug}/")
    assert res.status_code == 200
    assert res.headers["X-Frame-Options"] == "DENY"
    assert res.headers["Content-Security-Policy"] == "frame-ancestors 'none'"
