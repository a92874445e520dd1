"""python manage.py export_labels --project NAME --format kitti-object|kitti-tracking|json --out DIR"""

from __future__ import annotations

import json

from django.core.management.base import BaseCommand, CommandError

from sane.errors import InputError
from tasks.export import FORMATS, export_project
from tasks.models import Project


class Command(BaseCommand):
    help = ("Export a project's accepted labels (the reviewed QA consensus) as KITTI tracking label_02, "
            "KITTI object label_2 or sane-scene JSON files.")

    def add_arguments(self, parser):
        parser.add_argument("--project", required=True)
        parser.add_argument("--format", choices=FORMATS, required=True)
        parser.add_argument("--out", required=True, help="output folder (created when missing)")
        parser.add_argument("--scene", action="append", help="only this scene (repeatable)")
        parser.add_argument("--link-points", action="store_true",
                            help="json: refer to the stored point files instead of copying them")

    def handle(self, *args, project, format, out, scene, link_points, **options):
        try:
            project_row = Project.objects.get(name=project)
        except Project.DoesNotExist:
            raise CommandError(f"no project named {project!r}") from None
        scenes = None
        if scene:
            scenes = list(project_row.scenes.filter(name__in=scene).order_by("name"))
            missing = sorted(set(scene) - {s.name for s in scenes})
            if missing:
                raise CommandError(f"project {project!r} has no scene named {', '.join(missing)}")
        try:
            summary = export_project(project_row, format, out, scenes=scenes, link_points=link_points)
        except InputError as exc:
            raise CommandError(f"cannot export: {exc}") from None
        if not summary["scenes"]:
            self.stderr.write("nothing to export: no task has accepted labels yet (review the QA consensus first)")
        for s in summary["scenes"]:
            self.stderr.write(f"{s['scene']}: {s['frames']} frame(s), {s['boxes']} box(es)")
        for s in summary["skipped"]:
            self.stderr.write(f"skipped {s['scene']}: {s['reason']}")
        out = {k: summary[k] for k in ("project", "format", "out", "frames", "boxes")}
        out["skipped"] = [s["scene"] for s in summary["skipped"]]
        self.stdout.write(json.dumps(out))
