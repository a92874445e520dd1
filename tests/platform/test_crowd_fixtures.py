"""Shared set-up of the crowd tests (no tests here): tasks made row by row, a stubbed boto3 MTurk client.

The MTurk service cannot run here, so it is botocore's ``Stubber``: every call's parameters and every
canned response are checked against AWS's own MTurk service model.
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime, timedelta

import boto3
import pytest
from botocore.stub import Stubber

from tasks.models import AnnotationTask, Frame, Project, ReferenceBox, Scene

ENDPOINT = "https://mturk-requester.example.test"
SITE = "https://sane.example.org"
# a reference box with digits no page would print by chance
REFERENCE = dict(x=12.3457, y=-3.2109, z=-0.8765, length=4.1234, width=1.7654, height=1.5432, yaw=0.3219)


def make_task(name="crowd", frames=3, wanted=2, reward_cents=50, gold=True) -> AnnotationTask:
    project = Project.objects.create(name=name, assignments_per_task=wanted, reward_cents=reward_cents)
    scene = Scene.objects.create(project=project, name=f"{name}-scene", source="test", layout="json",
                                 source_key=uuid.uuid4().hex, frame_count=frames)
    rows = [Frame.objects.create(scene=scene, index=i, frame_id=f"{i:06d}", point_file=f"points/{i}.bin",
                                 point_count=100) for i in range(frames)]
    if gold:
        ReferenceBox.objects.create(frame=rows[0], class_name="Car", **REFERENCE)
    return AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=frames - 1,
                                         gold_frames=[0] if gold else [], assignments_wanted=wanted)


def mturk_client():
    return boto3.client("mturk", region_name="us-east-1", endpoint_url=ENDPOINT, aws_access_key_id="x",
                        aws_secret_access_key="y")


def hit(hit_id="3AQN9REUTFGXCRWFMS2Q7QA2SRUDYF", annotation="sane:x", max_assignments=2, **extra) -> dict:
    """A HIT as CreateHIT/GetHIT/ListHITs return it (checked against the service model by the Stubber)."""
    now = datetime(2026, 5, 1, 12, 0, tzinfo=UTC)
    return {"HITId": hit_id, "HITTypeId": "3X8Z0TYPE0000000000000000000001",
            "HITGroupId": "3GROUP0000000000000000000000001",
            "CreationTime": now, "Title": "t", "Description": "d", "HITStatus": "Assignable",
            "MaxAssignments": max_assignments, "Reward": "0.50", "Expiration": now + timedelta(days=7),
            "RequesterAnnotation": annotation, **extra}


def remote_assignment(assignment_id, worker_id, hit_id, status="Submitted") -> dict:
    t = datetime(2026, 5, 1, 13, 0, tzinfo=UTC)
    row = {"AssignmentId": assignment_id, "WorkerId": worker_id, "HITId": hit_id, "AssignmentStatus": status,
           "AcceptTime": t, "SubmitTime": t + timedelta(minutes=20)}
    if status == "Approved":
        row["ApprovalTime"] = t + timedelta(days=3)
    return row


def same_page(a: str, b: str) -> bool:
    """Two signed links to the same page of the same assignment (their timestamps may differ by a second)."""
    from workers.links import token_from_link

    (pa, sa), (pb, sb) = (u.rstrip("/").rsplit("/", 1) for u in (a, b))
    return pa == pb and token_from_link(sa) == token_from_link(sb)


@pytest.fixture
def crowd_settings(settings):
    """An HTTPS site (MTurk frames nothing else) and no back-off sleeps in retries."""
    settings.SITE_URL = SITE
    settings.MTURK_RETRY_BACKOFF_S = 0.0
    settings.MTURK_SERVICE_FAULT_RETRIES = 2
    return settings


@pytest.fixture
def stubbed():
    """A stubbed MTurk client and its Stubber; every queued response must have been used."""
    client = mturk_client()
    with Stubber(client) as stub:
        yield client, stub
        stub.assert_no_pending_responses()
