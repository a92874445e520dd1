"""python manage.py create_tasks --project NAME [--scene ID ...] [--size N]: split scenes into annotation tasks."""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from tasks.actions.tasks import create_tasks_for_scene
from tasks.models import AnnotationTask, Project, Scene


class Command(BaseCommand):
    help = ("Split a project's scenes into annotation tasks (frame ranges of the project's frames per task, "
            "gold frames mixed in), as the admin's 'Create annotation tasks' action does. Idempotent: ranges "
            "that already have a task are left as they are.")

    def add_arguments(self, parser):
        parser.add_argument("--project", help="project name (every scene of it unless --scene is given)")
        parser.add_argument("--scene", type=int, action="append", default=[], help="scene id (repeatable)")
        parser.add_argument("--size", type=int, default=None,
                            help="frames per task (default: the project's frames per task)")

    def handle(self, *args, project, scene, size, **options):
        if not project and not scene:
            raise CommandError("give --project NAME or --scene ID")
        if size is not None and size < 1:
            raise CommandError(f"--size must be at least 1, not {size}")
        scenes = Scene.objects.select_related("project").order_by("project__name", "name", "pk")
        if project:
            project_row = Project.objects.filter(name=project).first()
            if project_row is None:
                known = ", ".join(repr(n) for n in Project.objects.order_by("name").values_list("name", flat=True))
                raise CommandError(f"no project named {project!r} (projects: {known or 'none'})")
            scenes = scenes.filter(project=project_row)
        if scene:
            chosen = list(scenes.filter(pk__in=scene))
            missing = sorted(set(scene) - {s.pk for s in chosen})
            if missing:
                where = f" in project {project!r}" if project else ""
                raise CommandError(f"no scene with id {missing}{where}")
        else:
            chosen = list(scenes)
            if not chosen:
                raise CommandError(f"project {project!r} has no scene: import some first (import_scenes)")
        total = 0
        for s in chosen:
            made = create_tasks_for_scene(s, size=size)
            total += len(made)
            kept = AnnotationTask.objects.filter(scene=s).count() - len(made)
            note = "" if s.status == Scene.Status.READY else \
                f" (scene is {s.status}: precompute it before workers open its tasks)"
            self.stdout.write(f"scene {s.pk} {s.name!r}: {len(made)} new task(s), {kept} already there{note}")
        self.stdout.write(f"{total} task(s) created")
