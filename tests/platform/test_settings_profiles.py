"""Settings come from the environment; the production profile refuses insecure defaults."""

from __future__ import annotations

import os
import secrets
import subprocess
import sys

from tests.conftest import ROOT


def run_manage(*args, env_extra=None, drop=()):
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "manage.py", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


CLEAN = ("SECRET_KEY", "DEBUG", "ALLOWED_HOSTS", "SANE_PROFILE")


def test_development_check_is_clean():
    out = run_manage("check", drop=CLEAN)
    assert out.returncode == 0, out.stderr
    assert "no issues" in out.stdout


def test_production_refuses_insecure_defaults():
    out = run_manage("check", env_extra={"SANE_PROFILE": "production"}, drop=CLEAN)
    assert out.returncode != 0
    assert "SECRET_KEY" in out.stderr and "ALLOWED_HOSTS" in out.stderr


def test_production_refuses_debug():
    out = run_manage("check", env_extra={"SANE_PROFILE": "production", "DEBUG": "true",
                                         "SECRET_KEY": secrets.token_urlsafe(64), "ALLOWED_HOSTS": "x.org"},
                     drop=CLEAN)
    assert out.returncode != 0 and "DEBUG" in out.stderr


def test_production_check_deploy_is_clean():
    out = run_manage("check", "--deploy", "--fail-level", "WARNING",
                     env_extra={"SANE_PROFILE": "production", "SECRET_KEY": secrets.token_urlsafe(64),
                                "ALLOWED_HOSTS": "sane.example.org"}, drop=CLEAN)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "no issues" in out.stdout


def test_bad_boolean_is_a_clear_error():
    out = run_manage("check", env_extra={"DEBUG": "maybe"}, drop=CLEAN)
    assert out.returncode != 0 and "DEBUG='maybe' is not a boolean" in out.stderr


def test_s3_storage_selected_by_bucket():
    code = ("import django,os;django.setup();from django.conf import settings as s;"
            "print(s.STORAGES['default']['BACKEND'], s.STORAGES['default']['OPTIONS']['bucket_name'])")
    env = {**os.environ, "SANE_S3_BUCKET": "frames", "DJANGO_SETTINGS_MODULE": "sane_platform.settings"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["storages.backends.s3.S3Storage", "frames"]


def test_eager_jobs_without_broker_and_db_results():
    code = ("import django;django.setup();from django.conf import settings as s;"
            "print(s.CELERY_TASK_ALWAYS_EAGER, s.CELERY_RESULT_BACKEND, s.DATABASES['default']['ENGINE'])")
    env = {k: v for k, v in os.environ.items() if k not in ("CELERY_BROKER_URL", "REDIS_URL", "DATABASE_URL",
                                                            "CELERY_RESULT_BACKEND")}
    env["DJANGO_SETTINGS_MODULE"] = "sane_platform.settings"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.stdout.split() == ["True", "django-db", "django.db.backends.sqlite3"], out.stderr
