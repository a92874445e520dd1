"""python manage.py qa_report --project NAME --format html|csv|json [--out FILE] [--scene NAME] [--refresh]"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from sane.io.files import atomic_write
from tasks.models import Project
from tasks.qa_jobs import qa_sweep
from tasks.reports import FORMATS, TABLES, build_report, render


class Command(BaseCommand):
    help = ("The paper-style QA report of a project (Table 1 by tool configuration and worker group, Table 2 "
            "with bootstrap intervals and the speed-up over baseline, Table 3 per scene, workers ranked) as HTML "
            "with plots, CSV or JSON.")

    def add_arguments(self, parser):
        parser.add_argument("--project", required=True)
        parser.add_argument("--format", choices=FORMATS, default="html")
        parser.add_argument("--out", help="write here instead of standard output")
        parser.add_argument("--scene", help="only this scene (by name)")
        parser.add_argument("--table", choices=TABLES, help="CSV: only this table, as plain CSV")
        parser.add_argument("--refresh", action="store_true",
                            help="first run QA for every complete task (a no-op where the report is current)")

    def handle(self, *args, project, format, out, scene, table, refresh, **options):
        try:
            project_row = Project.objects.get(name=project)
        except Project.DoesNotExist:
            raise CommandError(f"no project named {project!r}") from None
        scene_row = None
        if scene:
            scene_row = project_row.scenes.filter(name=scene).first()
            if scene_row is None:
                raise CommandError(f"project {project!r} has no scene named {scene!r}")
        if refresh:
            done = qa_sweep(project_row.pk)
            self.stderr.write(f"QA: {done['reports']} new report(s), {done['unchanged']} unchanged")
        text = render(build_report(project_row, scene_row), format, table)
        if out:
            atomic_write(out, text)
            self.stderr.write(f"wrote {out}")
        else:
            self.stdout.write(text, ending="" if text.endswith("\n") else "\n")
