"""Create (or reset) the admin account and print its password: `make demo` calls this."""

from __future__ import annotations

import os
import secrets

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand


class Command(BaseCommand):
    help = "Create the superuser ADMIN (default 'admin') with a fresh random password and print it."

    def add_arguments(self, parser):
        parser.add_argument("--username", default=os.environ.get("SANE_ADMIN_USER", "admin"))
        parser.add_argument("--email", default=os.environ.get("SANE_ADMIN_EMAIL", "admin@localhost"))
        parser.add_argument(
            "--password",
            default=os.environ.get("SANE_ADMIN_PASSWORD"),
            help="use this password instead of a random one (env SANE_ADMIN_PASSWORD)",
        )

    def handle(self, *args, username, email, password, **options):
        password = password or secrets.token_urlsafe(12)
        User = get_user_model()
        user, created = User.objects.get_or_create(username=username, defaults={"email": email})
        user.is_staff = True
        user.is_superuser = True
        user.set_password(password)
        user.save()
        verb = "created" if created else "password reset for"
        self.stdout.write(f"admin account {verb}: username={username} password={password}")
