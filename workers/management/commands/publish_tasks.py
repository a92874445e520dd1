"""python manage.py publish_tasks --project NAME --backend builtin|mturk|prolific [--sandbox | --live] [--dry-run]
[--confirm DIGEST]

Prints the plan (what would be created and the cost) and, unless --dry-run, publishes: built-in start
links, MTurk HITs or Prolific studies. Publishing again never creates a second HIT or study. MTurk goes to
the sandbox unless --live is given or MTURK_SANDBOX is false: real money is never spent by default.
Prolific has no sandbox, so it publishes only the plan its dry run printed: ``--confirm DIGEST`` with the
digest that dry run shows (a plan that changed since is refused).
"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from tasks.models import Project
from workers.actions.publishing import plan_publication, publish_project
from workers.backends import NAMES
from workers.errors import CrowdError


class Command(BaseCommand):
    help = "Publish a project's open annotation tasks to a crowd backend (dry run first)."

    def add_arguments(self, parser):
        parser.add_argument("--project", required=True)
        parser.add_argument("--backend", required=True, choices=NAMES)
        where = parser.add_mutually_exclusive_group()
        where.add_argument("--sandbox", action="store_true", default=None, help="MTurk's sandbox (no real money)")
        where.add_argument("--live", action="store_true", help="MTurk's live marketplace (real money)")
        parser.add_argument("--dry-run", action="store_true", help="show what would be created and the cost")
        parser.add_argument("--confirm", default="", help="Prolific: the digest of the dry run you checked")

    def handle(self, *args, project, backend, sandbox, live, dry_run, confirm="", **options):
        sandbox = False if live else (True if sandbox else None)
        try:
            proj = Project.objects.get(name=project)
        except Project.DoesNotExist as exc:
            raise CommandError(f"no project named {project!r}") from exc
        digest = plan_publication(proj, backend, sandbox=sandbox).digest()
        unconfirmed = backend == "prolific" and not dry_run and confirm != digest
        if unconfirmed and confirm:
            self.stderr.write("the plan changed since the dry run with that digest: check it again")
        try:
            result = publish_project(proj, backend, sandbox=sandbox, dry_run=dry_run or unconfirmed)
        except CrowdError as exc:
            raise CommandError(f"nothing was published: {exc.message}") from exc
        plan = result.plan
        for item in plan.items:
            self.stdout.write(f"  {item.action:6s} {item.task}  {item.max_assignments} x "
                              f"({item.reward_cents}c + {item.fee_cents}c fee) = {item.cost_cents}c")
        for warning in plan.warnings:
            self.stderr.write(f"warning: {warning}")
        if plan.fee_note:
            self.stdout.write(plan.fee_note)
        self.stdout.write(("dry run: " if dry_run or unconfirmed else "") + plan.summary())
        if unconfirmed and plan.to_publish and not any("service fee" in w or "TOKEN" in w for w in plan.warnings):
            self.stdout.write(f"to publish this plan on Prolific: add --confirm {digest}")
        for pub in result.published:
            self.stdout.write(f"published {pub.task}: {pub.external_id} {pub.start_url}")
        for task, error in result.errors:
            self.stderr.write(f"failed {task}: {error}")
        if result.errors:
            raise CommandError(f"{len(result.errors)} task(s) could not be published")
