"""Schemathesis over the annotation API (``/api/schema/``): no input gives a server error, and every
answer is one the schema documents (status code and body), for a crowd link and for a staff login.

A bounded number of generated requests per operation (``EXAMPLES``, schema-valid and
schema-invalid ones) keeps this to a minute or two; the path's assignment id is mostly the real
one, so the requests reach the views and not only the 404.
"""

from __future__ import annotations

import itertools

import pytest
import schemathesis
from django.core.signals import request_finished, request_started
from django.core.wsgi import get_wsgi_application
from django.db import close_old_connections
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.generation.modes import GenerationMode
from schemathesis.specs.openapi.checks import response_schema_conformance, status_code_conformance

from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api_sequence, capability, make_assignment, scene  # noqa: F401

pytestmark = pytest.mark.django_db

EXAMPLES = 20  # per operation and mode
MODES = (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)  # requests the schema allows, and ones it refuses
CHECKS = [not_a_server_error, status_code_conformance, response_schema_conformance]
CSRF = "f" * 32  # the same secret as cookie and header: Django's CSRF check passes


@pytest.fixture(autouse=True)
def keep_test_connection():
    """As Django's test client does: a request must not close the test's database connection."""
    request_started.disconnect(close_old_connections)
    request_finished.disconnect(close_old_connections)
    yield
    request_started.connect(close_old_connections)
    request_finished.connect(close_old_connections)


def _fuzz(headers: dict, pk: int, cookies: dict | None = None) -> int:
    schema = schemathesis.openapi.from_wsgi("/api/schema/", get_wsgi_application())
    schema = schema.include(path_regex="^/api/assignments/")
    runs, statuses = 0, {}
    for result, mode in itertools.product(list(schema.get_all_operations()), MODES):
        operation = result.ok()

        @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck), phases=[Phase.explicit, Phase.generate])
        @given(case=operation.as_strategy(generation_mode=mode))
        def run(case):
            nonlocal runs
            if case.path_parameters and "id" in case.path_parameters and runs % 5:
                case.path_parameters["id"] = pk  # mostly the real assignment; now and then any id
            if cookies:  # the staff run: the session only (the crowd run tries malformed capabilities)
                case.cookies = {**(case.cookies or {}), **cookies}
                for name in [h for h in (case.headers or {}) if h.lower() == "x-sane-capability"]:
                    del case.headers[name]
            runs += 1
            response = case.call_and_validate(headers=headers, checks=CHECKS)
            statuses[response.status_code] = statuses.get(response.status_code, 0) + 1

        run()
    print("answers by status:", dict(sorted(statuses.items())))
    return runs


def test_fuzz_with_a_crowd_link(scene):
    a = make_assignment(scene)
    runs = _fuzz({"X-Sane-Capability": capability(a)}, a.pk)
    print(f"crowd link: {runs} requests, no server error")
    assert runs > 100


def test_fuzz_with_a_staff_login(scene, client, django_user_model):
    staff = django_user_model.objects.create_user("staff", password="pw", is_staff=True, is_superuser=True)
    client.force_login(staff)
    a = make_assignment(scene, worker=None, user=staff)
    cookies = {"sessionid": client.cookies["sessionid"].value, "csrftoken": CSRF}
    runs = _fuzz({"X-CSRFToken": CSRF}, a.pk, cookies)
    print(f"staff login: {runs} requests, no server error")
    assert runs > 100
