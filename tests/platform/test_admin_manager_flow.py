"""The project manager's admin (issue 26): one message per outcome of an import, publishing beside the
project's tasks through the one publish page, and the engine overrides documented and checked where
they are typed."""

from __future__ import annotations

import io
import json
from dataclasses import fields

import pytest
from django.contrib.messages import constants, get_messages
from django.core.management import call_command
from django.urls import reverse

from sane.oneclick import OneClickParams
from sane.tracking import TrackingParams
from tasks.models import AnnotationTask, Project, Scene
from tests.platform.fixtures import media_dir  # noqa: F401
from workers.models import Publication

pytestmark = pytest.mark.django_db


def _messages(res) -> list[tuple[int, str]]:
    return [(m.level, m.message) for m in get_messages(res.wsgi_request)]


def _import(client, project, **form):
    data = {"path": "", "labels": "reference", "synthetic": 0, "synthetic_frames": 2, **form}
    return client.post(reverse("admin:tasks_project_import", args=[project.pk]), data, follow=True)


# --- import: one message per outcome ---------------------------------------------------------------
def test_an_import_says_once_what_landed_and_then_that_nothing_is_new(admin_client, media_dir):
    project = Project.objects.create(name="imp")
    res = _import(admin_client, project, synthetic=1)
    [(level, text)] = _messages(res)
    scene = Scene.objects.get(project=project)
    assert level == constants.SUCCESS and "Imported 1 scene(s)" in text and "2 frames" in text
    assert "Next: select them below" in text and "Precompute" in text and "Create annotation tasks" in text
    # the list below shows just the new scene
    assert res.redirect_chain[-1][0].endswith(f"?id__in={scene.pk}")
    assert list(res.context["cl"].result_list) == [scene]

    res = _import(admin_client, project, synthetic=1)  # the same data again
    [(level, text)] = _messages(res)
    assert level == constants.INFO and text.startswith("Already imported, nothing new: synthetic-0")
    assert "Next" not in text and Scene.objects.filter(project=project).count() == 1

    res = _import(admin_client, project, synthetic=2)  # one known, one new: one message for each
    got = _messages(res)
    assert [level for level, _ in got] == [constants.SUCCESS, constants.INFO]
    assert "Imported 1 scene(s): synthetic-1" in got[0][1] and "synthetic-0" in got[1][1]
    assert [s.name for s in res.context["cl"].result_list] == ["synthetic-1"]  # the new one, to select


def test_a_failed_import_shows_the_reason_on_the_form_and_points_nowhere(admin_client, media_dir, settings,
                                                                          tmp_path):
    project = Project.objects.create(name="bad")
    res = _import(admin_client, project, path=str(tmp_path / "missing"))
    page = res.content.decode()
    assert res.redirect_chain == [] and _messages(res) == []
    assert "Nothing imported: cannot read" in page and "missing" in page and "Nothing was stored" in page
    assert "select them below" not in page

    settings.SANE_MAX_POINTS_PER_FRAME = 10  # read fine, refused by the import: the scene is not stored
    res = _import(admin_client, project, synthetic=1)
    page = res.content.decode()
    assert res.redirect_chain == [] and _messages(res) == []
    assert "Nothing imported: synthetic-0:" in page and "Nothing of it was stored" in page
    assert not Scene.objects.filter(project=project).exists()
    assert not any(media_dir.rglob("*.bin"))

    res = _import(admin_client, project)  # neither a path nor synthetic scenes
    assert _messages(res) == [] and "give a data path, or a number of synthetic scenes" in res.content.decode()


# --- publishing beside the tasks ------------------------------------------------------------------------
@pytest.fixture
def tasks(media_dir):
    call_command("import_scenes", project="pub", synthetic=1, synthetic_frames=6, stdout=io.StringIO())
    call_command("create_tasks", "--project", "pub", "--size", "2", stdout=io.StringIO())
    return list(AnnotationTask.objects.filter(scene__project__name="pub").order_by("pk"))


def test_the_project_page_links_to_the_publish_page(admin_client, tasks):
    project = tasks[0].scene.project
    page = admin_client.get(reverse("admin:tasks_project_change", args=[project.pk])).content.decode()
    publish = reverse("admin:workers_publication_publish") + f"?project={project.pk}"
    assert f'href="{publish}"' in page and "Publish tasks…" in page
    assert f'href="{reverse("admin:tasks_project_import", args=[project.pk])}"' in page  # beside Import scenes
    form = admin_client.get(publish).content.decode()
    assert f'<option value="{project.pk}" selected>' in form


def test_the_tasks_list_publishes_the_selected_tasks_through_the_publish_page(admin_client, tasks):
    assert len(tasks) == 3
    project = tasks[0].scene.project
    chosen = tasks[:2]
    res = admin_client.post(reverse("admin:tasks_annotationtask_changelist"),
                            {"action": "publish_selected", "_selected_action": [t.pk for t in chosen]})
    ids = ",".join(str(t.pk) for t in chosen)
    assert res.status_code == 302
    assert res["Location"] == reverse("admin:workers_publication_publish") + f"?project={project.pk}&tasks={ids}"
    page = admin_client.get(res["Location"]).content.decode()
    assert "Only the 2 task(s) selected" in page and f'value="{ids}"' in page

    url = reverse("admin:workers_publication_publish")
    dry = admin_client.post(url, {"project": project.pk, "backend": "builtin", "tasks": ids}).content.decode()
    # the dry run: the two tasks only, with the cost (3 assignments x 50c each), nothing written yet
    assert "2 of 2 task(s) of pub to publish on builtin: 6 assignment(s), cost $3.00" in dry
    assert f'<input type="hidden" name="tasks" value="{ids}">' in dry and not Publication.objects.exists()
    res = admin_client.post(url, {"project": project.pk, "backend": "builtin", "tasks": ids, "confirm": "1"},
                            follow=True)
    assert "published 2 task(s) on builtin" in res.content.decode().lower()
    assert sorted(Publication.objects.values_list("task_id", flat=True)) == [t.pk for t in chosen]
    assert all(p.start_url in res.content.decode() for p in Publication.objects.all())

    # a selected task that is no longer open is left out, and the dry run says so
    AnnotationTask.objects.filter(pk=tasks[2].pk).update(status=AnnotationTask.Status.REVIEWED)
    dry = admin_client.post(url, {"project": project.pk, "backend": "builtin",
                                  "tasks": f"{ids},{tasks[2].pk}"}).content.decode()
    assert "1 selected task(s) are no longer open and are left out" in dry and "(reviewed)" in dry
    assert "0 of 2 task(s)" in dry  # the two published ones are kept, not published twice
    AnnotationTask.objects.filter(pk=tasks[2].pk).update(status=AnnotationTask.Status.DRAFT)

    # the command publishes the rest, through the same code: the two stay as they are
    out = io.StringIO()
    call_command("publish_tasks", "--project", "pub", "--backend", "builtin", stdout=out)
    assert "1 of 3 task(s)" in out.getvalue() and Publication.objects.count() == 3


def test_a_selection_across_projects_or_a_task_of_another_project_is_refused(admin_client, tasks, media_dir):
    call_command("import_scenes", project="other", synthetic=1, synthetic_frames=2, seed=5, stdout=io.StringIO())
    call_command("create_tasks", "--project", "other", stdout=io.StringIO())
    stranger = AnnotationTask.objects.get(scene__project__name="other")
    res = admin_client.post(reverse("admin:tasks_annotationtask_changelist"),
                            {"action": "publish_selected", "_selected_action": [tasks[0].pk, stranger.pk]},
                            follow=True)
    [(level, text)] = _messages(res)
    assert level == constants.ERROR and "belong to 2 projects" in text
    res = admin_client.post(reverse("admin:workers_publication_publish"),
                            {"project": tasks[0].scene.project.pk, "backend": "builtin", "tasks": str(stranger.pk),
                             "confirm": "1"})
    assert res.status_code == 200 and "belong to another project than pub" in res.content.decode()
    assert not Publication.objects.exists()


# --- the engine overrides, documented where they are typed ------------------------------------------
def _project_form(project, **changes) -> dict:
    data = {"name": project.name, "description": "", "ontology": json.dumps(project.ontology),
            "oneclick_params": "{}", "tracking_params": "{}", "default_tracker": "guided",
            "assignments_per_task": 3, "frames_per_task": 10, "gold_share": 0.1, "reward_cents": 50,
            "holdback_share": 0.2, "holdback_seed": 0,
            "experiment-TOTAL_FORMS": 0, "experiment-INITIAL_FORMS": 0, "experiment-MIN_NUM_FORMS": 0,
            "experiment-MAX_NUM_FORMS": 1, "_save": "Save"}
    data.update(changes)
    return data


def test_the_project_form_lists_every_override_key_with_its_unit_and_default(admin_client):
    project = Project.objects.create(name="params")
    page = admin_client.get(reverse("admin:tasks_project_change", args=[project.pk])).content.decode()
    for field_name, cls in (("oneclick_params", OneClickParams), ("tracking_params", TrackingParams)):
        for f in fields(cls):
            assert f'id="param-{field_name}-{f.name}"' in page, f.name
        assert f"The {len(fields(cls))} keys, their units and defaults" in page
    row = page.split('id="param-oneclick_params-radius"')[1].split("</tr>")[0]
    assert "<code>0.45</code>" in row and "<td>m</td>" in row and "Growing radius" in row
    row = page.split('id="param-tracking_params-accel_std"')[1].split("</tr>")[0]
    assert "<code>2.0</code>" in row and "<td>m/s^2</td>" in row
    assert "Lengths are metres, angles radians, times seconds." in page
    assert "overrides of OneClickParams" not in page


def test_a_bad_override_is_refused_at_save_with_the_reason(admin_client):
    project = Project.objects.create(name="params")
    url = reverse("admin:tasks_project_change", args=[project.pk])
    bad = [
        ({"oneclick_params": '{"radiuss": 0.5}'}, "one-click: unknown key &#x27;radiuss&#x27; (did you mean "
                                                  "&#x27;radius&#x27;?)"),
        ({"tracking_params": '{"padding": "wide"}'}, "tracking: padding must be number in m like its default 1.0, "
                                                     "got &quot;wide&quot;"),
        ({"tracking_params": '{"dt": 0}'}, "dt must be &gt; 0"),
        ({"oneclick_params": "[1, 2]"}, "must be a JSON object of key: value, not list"),
    ]
    for changes, message in bad:
        res = admin_client.post(url, _project_form(project, **changes))
        assert res.status_code == 200 and message in res.content.decode(), changes
        project.refresh_from_db()
        assert project.oneclick_params == {} and project.tracking_params == {}
    res = admin_client.post(url, _project_form(project, oneclick_params='{"radius": 0.5}',
                                               tracking_params='{"padding": 1.5, "refine": false}'))
    assert res.status_code == 302
    project.refresh_from_db()
    assert project.oneclick_params == {"radius": 0.5} and project.tracking_params == {"padding": 1.5, "refine": False}
