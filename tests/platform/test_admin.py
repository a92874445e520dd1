"""The project manager's admin: every list renders, import and bulk actions work."""

from __future__ import annotations

import pytest
from django.urls import reverse

from tasks.actions.tasks import split_ranges
from tasks.models import AnnotationTask, Project, Scene
from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db

MODELS = ["project", "scene", "frame", "proposal", "referencebox", "annotationtask", "assignment", "box",
          "annotationevent"]


@pytest.fixture
def demo_scene(media_dir, admin_client):
    project = Project.objects.create(name="p", frames_per_task=2)
    res = admin_client.post(reverse("admin:tasks_project_import", args=[project.pk]),
                            {"path": "", "labels": "reference", "synthetic": 1, "synthetic_frames": 2})
    assert res.status_code == 302
    return Scene.objects.get(project=project)


@pytest.mark.parametrize("model", MODELS)
def test_changelists_render(admin_client, demo_scene, model):
    res = admin_client.get(reverse(f"admin:tasks_{model}_changelist"))
    assert res.status_code == 200


def test_scene_list_filters_and_search(admin_client, demo_scene):
    url = reverse("admin:tasks_scene_changelist")
    assert demo_scene.name.encode() in admin_client.get(url, {"q": demo_scene.name}).content
    assert admin_client.get(url, {"status__exact": "imported"}).status_code == 200


def test_import_view_reports_bad_path(admin_client, media_dir, tmp_path):
    project = Project.objects.create(name="q")
    res = admin_client.post(reverse("admin:tasks_project_import", args=[project.pk]),
                            {"path": str(tmp_path), "labels": "reference", "synthetic": 0,
                             "synthetic_frames": 2}, follow=True)
    assert b"cannot read" in res.content
    assert not Scene.objects.filter(project=project).exists()


def test_precompute_and_create_tasks_actions(admin_client, demo_scene):
    url = reverse("admin:tasks_scene_changelist")
    admin_client.post(url, {"action": "precompute", "_selected_action": [demo_scene.pk]})
    demo_scene.refresh_from_db()
    assert demo_scene.status == Scene.Status.READY  # eager jobs without a broker
    admin_client.post(url, {"action": "create_tasks", "_selected_action": [demo_scene.pk]})
    tasks = AnnotationTask.objects.filter(scene=demo_scene)
    assert tasks.count() == len(split_ranges(demo_scene.frame_count, 2))
    admin_client.post(url, {"action": "create_tasks", "_selected_action": [demo_scene.pk]})
    assert AnnotationTask.objects.filter(scene=demo_scene).count() == tasks.count()  # idempotent


def test_proposals_are_read_only(admin_client, demo_scene):
    assert admin_client.get(reverse("admin:tasks_proposal_add")).status_code == 403


@pytest.mark.parametrize("n,size,expected", [(0, 10, []), (5, 10, [(0, 4)]), (12, 5, [(0, 4), (5, 11)]),
                                             (10, 5, [(0, 4), (5, 9)]), (13, 5, [(0, 4), (5, 9), (10, 12)])])
def test_split_ranges(n, size, expected):
    assert split_ranges(n, size) == expected
