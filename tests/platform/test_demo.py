"""`make demo`'s loader: a precomputed synthetic scene with tasks and a staff assignment, once."""

from __future__ import annotations

import io

import pytest
from django.core.management import call_command

from tasks.models import AnnotationTask, Assignment, Proposal, Scene
from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db


def test_demo_setup_is_ready_and_idempotent(media_dir, admin_user, client):
    out = io.StringIO()
    call_command("demo_setup", frames=2, stdout=out)
    scene = Scene.objects.get()
    assert scene.status == Scene.Status.READY
    assert Proposal.objects.filter(frame__scene=scene).exists()
    assert AnnotationTask.objects.filter(scene=scene).count() == 1
    assignment = Assignment.objects.get(user=admin_user)
    url = out.getvalue().split("annotate as admin: ")[1].split()[0]
    assert url.endswith(f"/annotate/assignment/{assignment.pk}/")
    before = (Scene.objects.count(), Proposal.objects.count(), AnnotationTask.objects.count(),
              Assignment.objects.count())
    call_command("demo_setup", frames=2, stdout=io.StringIO())
    assert (Scene.objects.count(), Proposal.objects.count(), AnnotationTask.objects.count(),
            Assignment.objects.count()) == before
    client.force_login(admin_user)
    assert client.get(url.split("8000", 1)[-1]).status_code == 200
