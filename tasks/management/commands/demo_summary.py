"""The closing block of `make demo`: where the server runs, the admin account and the annotation link.

It reads only (``bootstrap_admin --remember FILE`` kept the password it set; a password set another
way is not known here and the block says so).
"""

from __future__ import annotations

from django.conf import settings
from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand

from tasks.management.commands.bootstrap_admin import remembered_password
from tasks.management.commands.demo_setup import staff_annotation_link
from tasks.models import Project


class Command(BaseCommand):
    help = "Print the demo's URLs, admin account and annotation link (what `make demo` ends with)."

    def add_arguments(self, parser):
        parser.add_argument("--project", default="Demo")
        parser.add_argument("--remember", default=None, metavar="FILE",
                            help="the file bootstrap_admin --remember kept the admin password in")

    def handle(self, *args, project, remember, **options):
        site = settings.SITE_URL
        staff = get_user_model().objects.filter(is_superuser=True).order_by("pk").first()
        project_row = Project.objects.filter(name=project).first()
        link = staff_annotation_link(project_row) if project_row else None
        if staff is None:
            account = "no admin account (run manage.py bootstrap_admin)"
        else:
            password = remembered_password(remember, staff)
            account = f"username={staff.get_username()} " + (
                f"password={password}" if password else
                "password unchanged (make demo RESET_ADMIN=1 sets a new one and prints it)")
        lines = [
            "",
            "=" * 78,
            f"SAnE is starting on {site}/",
            f"  admin (project managers): {site}/admin/",
            f"      account:              {account}",
            f"  annotate (staff link):    {link[1] if link else '- (no demo task yet)'}",
            f"  review (reviewers):       {site}/review/",
            f"  API documentation:        {site}/api/docs/",
            "  stop the server with Ctrl+C; `make demo` again keeps the data and the admin password",
            "=" * 78,
            "",
        ]
        self.stdout.write("\n".join(lines))
