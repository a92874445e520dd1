"""The project manager's first hour (issue 17): admin names, rounded timestamps, lists that fit, the
import form's explanations, and the create_tasks command."""

from __future__ import annotations

import io

import pytest
from django.apps import apps
from django.contrib import admin
from django.core.management import CommandError, call_command
from django.urls import reverse

from tasks.admin import FrameAdmin
from tasks.models import AnnotationTask, Assignment, Frame, Project, Scene
from tests.platform.fixtures import media_dir  # noqa: F401
from workers.models import Publication

pytestmark = pytest.mark.django_db


@pytest.fixture
def scene(media_dir):
    call_command("import_scenes", project="pm", synthetic=1, synthetic_frames=6, stdout=io.StringIO())
    return Scene.objects.get(project__name="pm")


def test_admin_names_read_as_english():
    names = {m._meta.verbose_name_plural for m in apps.get_app_config("tasks").get_models()}
    assert {"boxes", "consensus boxes", "reference boxes", "QA reports"} <= names
    assert not any(n.endswith("boxs") or n.startswith("Qa ") or n.startswith("qa ") for n in names)


def test_objects_are_named_not_numbered(scene, admin_user):
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    a = Assignment.objects.create(task=task, user=admin_user)
    assert str(a) == f"assignment {a.pk} of admin (assigned)" and "object" not in str(a)
    box = scene.frames.get(index=0).reference_boxes.first()
    assert "object" not in str(box) and box.class_name in str(box)


def test_frame_timestamps_show_rounded(scene, admin_client):
    frame = Frame.objects.filter(scene=scene).first()
    frame.timestamp = 0.1 + 0.2  # 0.30000000000000004
    frame.save(update_fields=["timestamp"])
    assert FrameAdmin(Frame, admin.site).timestamp_s(frame) == "0.3"
    page = admin_client.get(reverse("admin:tasks_frame_changelist")).content.decode()
    assert "0.30000000000000004" not in page and ">0.3<" in page
    detail = admin_client.get(reverse("admin:tasks_frame_change", args=[frame.pk])).content.decode()
    assert "0.30000000000000004" not in detail


def test_lists_keep_their_columns_few_and_the_start_link_near_the_front(scene, admin_client):
    scenes = admin.site._registry[Scene]
    assert len(scenes.list_display) <= 6
    page = admin_client.get(reverse("admin:tasks_scene_changelist")).content.decode()
    assert "ready" in page or "imported" in page
    pubs = admin.site._registry[Publication].list_display
    assert len(pubs) <= 9 and pubs.index("link") <= 1
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    Publication.objects.create(task=task, backend="builtin", slug="s1", request_token="sane-s1",
                               start_url="http://127.0.0.1:8301/crowd/start/s1/", max_assignments=3,
                               reward_cents=50, fee_cents=0, assignment_duration_s=3600, lifetime_s=86400)
    page = admin_client.get(reverse("admin:workers_publication_changelist")).content.decode()
    assert 'href="http://127.0.0.1:8301/crowd/start/s1/"' in page and "0 / 3" in page


def test_import_form_explains_labels_and_points_to_precompute(admin_client, media_dir):
    project = Project.objects.create(name="q")
    page = admin_client.get(reverse("admin:tasks_project_import", args=[project.pk])).content.decode()
    for mode in ("reference", "proposals", "ignore"):
        assert f'value="{mode}"' in page
    assert "ground truth" in page and "accept or fix" in page and "not imported" in page
    assert "Precompute" in page and "create_tasks" in page
    res = admin_client.post(reverse("admin:tasks_project_import", args=[project.pk]),
                            {"path": "", "labels": "reference", "synthetic": 1, "synthetic_frames": 2}, follow=True)
    assert "Precompute" in res.content.decode()


# --- create_tasks -----------------------------------------------------------------------------------
def test_create_tasks_splits_like_the_admin_action_and_is_idempotent(scene):
    Project.objects.filter(pk=scene.project_id).update(frames_per_task=2, gold_share=0.0)
    out = io.StringIO()
    call_command("create_tasks", "--project", "pm", stdout=out)
    ranges = list(AnnotationTask.objects.filter(scene=scene).order_by("frame_start")
                  .values_list("frame_start", "frame_end"))
    assert ranges == [(0, 1), (2, 3), (4, 5)]
    assert "3 new task(s), 0 already there" in out.getvalue() and "precompute it" in out.getvalue()
    again = io.StringIO()
    call_command("create_tasks", "--scene", str(scene.pk), stdout=again)
    assert "0 new task(s), 3 already there" in again.getvalue()
    assert AnnotationTask.objects.filter(scene=scene).count() == 3


def test_create_tasks_size_and_errors(scene):
    call_command("create_tasks", "--scene", str(scene.pk), "--size", "3", stdout=io.StringIO())
    assert list(AnnotationTask.objects.values_list("frame_start", "frame_end").order_by("frame_start")) == \
        [(0, 2), (3, 5)]
    with pytest.raises(CommandError, match="no project named 'nope'.*'pm'"):
        call_command("create_tasks", "--project", "nope")
    with pytest.raises(CommandError, match=r"no scene with id \[999\]"):
        call_command("create_tasks", "--scene", "999")
    with pytest.raises(CommandError, match="--project NAME or --scene ID"):
        call_command("create_tasks")
    with pytest.raises(CommandError, match="--size must be at least 1"):
        call_command("create_tasks", "--project", "pm", "--size", "0")
    Project.objects.create(name="empty")
    with pytest.raises(CommandError, match="has no scene"):
        call_command("create_tasks", "--project", "empty")
