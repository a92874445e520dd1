"""Load the demo project: a synthetic scene (and SANE_DEMO_DATA when set), precomputed, with tasks."""

from __future__ import annotations

import os

from django.conf import settings
from django.contrib.auth import get_user_model
from django.core.management import call_command
from django.core.management.base import BaseCommand
from django.urls import reverse

from tasks.actions.experiments import configuration_for
from tasks.actions.tasks import create_tasks_for_scene
from tasks.models import AnnotationTask, Assignment, Project


class Command(BaseCommand):
    help = "Import and precompute the demo scenes (idempotent: a second run changes nothing)."

    def add_arguments(self, parser):
        parser.add_argument("--project", default="Demo")
        parser.add_argument("--data", default=os.environ.get("SANE_DEMO_DATA", ""),
                            help="a real data folder to import as well (env SANE_DEMO_DATA)")
        parser.add_argument("--frames", type=int, default=10, help="frames of the synthetic scene")

    def handle(self, *args, project, data, frames, **options):
        paths = [data] if data else []
        call_command("import_scenes", *paths, project=project, synthetic=1, synthetic_frames=frames,
                     stdout=self.stdout, stderr=self.stderr)
        project_row = Project.objects.get(name=project)
        pending = [s.pk for s in project_row.scenes.exclude(status="ready")]
        if pending:
            call_command("precompute", *sum((["--scene", str(pk)] for pk in pending), []), "--wait",
                         stdout=self.stdout, stderr=self.stderr)
        made = sum(len(create_tasks_for_scene(scene)) for scene in project_row.scenes.all())
        self.stdout.write(f"demo project {project!r}: {project_row.scenes.count()} scene(s), {made} new task(s)")
        link = staff_annotation_link(project_row, create=True)
        if link:
            self.stdout.write(f"annotate as {link[0]}: {link[1]}")


def staff_annotation_link(project_row: Project, create: bool = False) -> tuple[str, str] | None:
    """(username, URL) of the first superuser's assignment on the project's first task; with ``create``
    the assignment is made when missing (else None is returned)."""
    staff = get_user_model().objects.filter(is_superuser=True).order_by("pk").first()
    task = AnnotationTask.objects.filter(scene__project=project_row).order_by("pk").first()
    if not (staff and task):
        return None
    assignment = Assignment.objects.filter(task=task, user=staff).first()
    if assignment is None:
        if not create:
            return None
        assignment = Assignment.objects.create(task=task, user=staff, tool_config=configuration_for(task, user=staff))
    return staff.get_username(), f"{settings.SITE_URL}{reverse('tasks:annotate-staff', args=[assignment.pk])}"
