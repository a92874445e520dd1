"""python manage.py publish_tasks --project NAME --backend builtin|mturk [--sandbox | --live] [--dry-run]

Prints the plan (what would be created and the cost) and, unless --dry-run, publishes: built-in start
links, or MTurk HITs. Publishing again never creates a second HIT. MTurk goes to the sandbox unless
--live is given or MTURK_SANDBOX is false: real money is never spent by default.
"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from tasks.models import Project
from workers.actions.publishing import publish_project
from workers.backends import NAMES


class Command(BaseCommand):
    help = "Publish a project's open annotation tasks to a crowd backend (dry run first)."

    def add_arguments(self, parser):
        parser.add_argument("--project", required=True)
        parser.add_argument("--backend", required=True, choices=NAMES)
        where = parser.add_mutually_exclusive_group()
        where.add_argument("--sandbox", action="store_true", default=None, help="MTurk's sandbox (no real money)")
        where.add_argument("--live", action="store_true", help="MTurk's live marketplace (real money)")
        parser.add_argument("--dry-run", action="store_true", help="show what would be created and the cost")

    def handle(self, *args, project, backend, sandbox, live, dry_run, **options):
        sandbox = False if live else (True if sandbox else None)
        try:
            proj = Project.objects.get(name=project)
        except Project.DoesNotExist as exc:
            raise CommandError(f"no project named {project!r}") from exc
        result = publish_project(proj, backend, sandbox=sandbox, dry_run=dry_run)
        plan = result.plan
        for item in plan.items:
            self.stdout.write(f"  {item.action:6s} {item.task}  {item.max_assignments} x "
                              f"({item.reward_cents}c + {item.fee_cents}c fee) = {item.cost_cents}c")
        for warning in plan.warnings:
            self.stderr.write(f"warning: {warning}")
        self.stdout.write(("dry run: " if dry_run else "") + plan.summary())
        for pub in result.published:
            self.stdout.write(f"published {pub.task}: {pub.external_id} {pub.start_url}")
        for task, error in result.errors:
            self.stderr.write(f"failed {task}: {error}")
        if result.errors:
            raise CommandError(f"{len(result.errors)} task(s) could not be published")
