"""Create the admin account (or keep the one there) and print how to log in: `make demo` calls this.

An existing account keeps its password unless asked (``--reset-password``, ``make demo RESET_ADMIN=1``,
or an explicit ``--password`` / SANE_ADMIN_PASSWORD). ``--remember FILE`` keeps a password this command
set in FILE (mode 600) so ``demo_summary`` can repeat it; nothing else reads it.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError

_TRUE = {"1", "true", "yes", "on"}


def remembered_password(path: str | os.PathLike | None, user) -> str | None:
    """The password kept in ``path`` when it still is ``user``'s password, else None."""
    if not path or user is None:
        return None
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    if len(lines) < 2 or lines[0] != user.get_username():
        return None
    return lines[1] if user.check_password(lines[1]) else None


def remember_password(path: str | os.PathLike | None, username: str, password: str) -> None:
    if not path:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(f"{username}\n{password}\n")
    os.chmod(path, 0o600)


class Command(BaseCommand):
    help = ("Create the superuser (default 'admin') with a random password and print it; an existing account "
            "keeps its password unless --reset-password (or an explicit --password) is given.")

    def add_arguments(self, parser):
        parser.add_argument("--username", default=os.environ.get("SANE_ADMIN_USER", "admin"))
        parser.add_argument("--email", default=os.environ.get("SANE_ADMIN_EMAIL", "admin@localhost"))
        parser.add_argument(
            "--password",
            default=os.environ.get("SANE_ADMIN_PASSWORD"),
            help="set this password (env SANE_ADMIN_PASSWORD), on a new or an existing account",
        )
        parser.add_argument(
            "--reset-password", action="store_true",
            default=os.environ.get("SANE_RESET_ADMIN", "").strip().lower() in _TRUE,
            help="give an existing account a new random password (env SANE_RESET_ADMIN=1; make demo RESET_ADMIN=1)",
        )
        parser.add_argument("--remember", default=None, metavar="FILE",
                            help="keep a password set here in FILE (mode 600) for demo_summary to repeat")

    def handle(self, *args, username, email, password, reset_password, remember, **options):
        if not username:
            raise CommandError("--username must not be empty")
        User = get_user_model()
        user = User.objects.filter(username=username).first()
        if user is not None and not password and not reset_password:
            kept = remembered_password(remember, user)
            shown = f"password={kept}" if kept else "password unchanged"
            self.stdout.write(f"admin account kept: username={username} {shown} "
                              "(make demo RESET_ADMIN=1 or bootstrap_admin --reset-password sets a new one)")
            return
        password = password or secrets.token_urlsafe(12)
        created = user is None
        if created:
            user = User(username=username, email=email)
        user.is_staff = True
        user.is_superuser = True
        user.set_password(password)
        user.save()
        remember_password(remember, username, password)
        verb = "created" if created else "password reset for"
        self.stdout.write(f"admin account {verb}: username={username} password={password}")
