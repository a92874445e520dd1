"""The closing block of `make demo`: where the server runs, which links need the admin's sign-in (admin,
staff annotation link, review) and which do not (a crowd worker's start link, the API docs), and the
admin account.

It lives with the crowd because it names a crowd start link (the demo's first task published on the
built-in back end by `publish_tasks`, the step before it), and only the crowd may read both the work
and the crowd. It reads only (``bootstrap_admin --remember FILE`` kept the password it set; a password
set another way is not known here and the block says so).
"""

from __future__ import annotations

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand

from tasks.management.commands.bootstrap_admin import remembered_password
from tasks.management.commands.demo_setup import staff_annotation_link
from tasks.models import Project
from workers import conf
from workers.actions.publishing import start_url
from workers.models import Publication


def crowd_start(project_row: Project | None) -> tuple[str, int] | None:
    """(start link, workers it takes) of the project's first task published on the built-in back end
    and still offered; the link is built on today's SANE_SITE_URL (`make demo PORT=8301` after a
    first `make demo` links to 8301)."""
    if project_row is None:
        return None
    pub = Publication.objects.filter(task__scene__project=project_row, backend="builtin",
                                     status=Publication.Status.PUBLISHED).order_by("task_id").first()
    return (start_url("builtin", pub.slug), pub.max_assignments) if pub else None


class Command(BaseCommand):
    help = "Print the demo's URLs, which need the admin sign-in, the admin account and the start links."

    def add_arguments(self, parser):
        parser.add_argument("--project", default="Demo")
        parser.add_argument("--remember", default=None, metavar="FILE",
                            help="the file bootstrap_admin --remember kept the admin password in")

    def handle(self, *args, project, remember, **options):
        site = conf.site_url()
        staff = get_user_model().objects.filter(is_superuser=True).order_by("pk").first()
        project_row = Project.objects.filter(name=project).first()
        link = staff_annotation_link(project_row) if project_row else None
        crowd = crowd_start(project_row)
        if staff is None:
            account = "no admin account (run manage.py bootstrap_admin)"
        else:
            password = remembered_password(remember, staff)
            account = f"username={staff.get_username()} " + (
                f"password={password}" if password else
                "password unchanged (make demo RESET_ADMIN=1 sets a new one and prints it)")
        publish = f"manage.py publish_tasks --project {project} --backend builtin"
        lines = [
            "",
            "=" * 78,
            f"SAnE is starting on {site}/",
            f"  admin account:            {account}",
            "  sign in with it first (the links below send you to the sign-in page until you do):",
            f"    admin (project managers): {site}/admin/",
            f"    annotate (staff link):    {link[1] if link else '- (no demo task yet)'}",
            f"    review (reviewers):       {site}/review/",
            "  no sign-in needed:",
            f"    crowd worker start link:  {crowd[0] if crowd else f'- (no task published yet: {publish})'}",
            *([f"        (built-in back end: each browser that starts becomes a crowd worker, {crowd[1]} on this",
               "         task; a private window shows what a worker sees)"] if crowd else []),
            f"    API documentation:        {site}/api/docs/",
            "  stop the server with Ctrl+C; `make demo` again keeps the data and the admin password",
            "=" * 78,
            "",
        ]
        self.stdout.write("\n".join(lines))
