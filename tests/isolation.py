"""Loaded first (``-p tests.isolation`` in pyproject's addopts): tests never write into the checkout.

Django reads ``SANE_VAR_DIR`` (the SQLite test database, local media, worker logs) when pytest-django
imports the settings, before any conftest runs; a private temporary folder is set here unless the
caller chose one.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

if not os.environ.get("SANE_VAR_DIR"):
    _var = tempfile.mkdtemp(prefix="sane-test-var-")
    os.environ["SANE_VAR_DIR"] = _var
    atexit.register(shutil.rmtree, _var, ignore_errors=True)


def pytest_collection_modifyitems(session, config, items):
    """``SANE_TEST_ORDER=reverse`` runs the suite backwards (CI's newcomer run does): a test that
    only passes after another one has run fails in one of the two orders."""
    order = os.environ.get("SANE_TEST_ORDER", "").strip().lower()
    if order not in ("", "forward", "reverse"):
        raise ValueError(f"SANE_TEST_ORDER must be forward or reverse, not {order!r}")
    if order == "reverse":
        items.reverse()
