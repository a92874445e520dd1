"""Every log line is printed once (issue 17): no logger's record reaches two console handlers."""

from __future__ import annotations

import io
import logging
import logging.config

import pytest
from django.conf import settings
from django.utils.log import DEFAULT_LOGGING


@pytest.fixture
def configured(settings):
    """Logging as the web process configures it (Django's defaults, then LOGGING), under DEBUG (runserver),
    every stream handler writing to one buffer; restored afterwards."""
    settings.DEBUG = True
    saved = {name: (lg.handlers[:], lg.level, lg.propagate) for name, lg in
             [("", logging.getLogger())] + [(n, logging.getLogger(n)) for n in ("django", "django.server")]}
    logging.config.dictConfig(DEFAULT_LOGGING)
    logging.config.dictConfig(settings.LOGGING)
    buffer = io.StringIO()
    for lg in (logging.getLogger(), logging.getLogger("django"), logging.getLogger("django.server")):
        for h in lg.handlers:
            if isinstance(h, logging.StreamHandler):
                h.setStream(buffer)
    yield buffer
    for name, (handlers, level, propagate) in saved.items():
        lg = logging.getLogger(name)
        lg.handlers[:] = handlers
        lg.setLevel(level)
        lg.propagate = propagate


@pytest.mark.parametrize("name", ["django.request", "django", "django.server", "tasks.jobs", "workers"])
def test_one_record_is_printed_once(configured, name):
    logging.getLogger(name).warning("marker-%s", name)
    assert configured.getvalue().count(f"marker-{name}") == 1


def test_settings_give_django_no_second_console():
    assert settings.LOGGING["loggers"]["django"]["handlers"] == []
