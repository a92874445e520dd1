"""The reviewer's form endpoints (staff only, outside the OpenAPI schema) never answer a server error:
hypothesis posts arbitrary text, numbers, NUL characters and huge values to add, fix and accept-all,
and a refused request leaves the consensus boxes as they were."""

from __future__ import annotations

import pytest
from django.contrib import admin
from django.urls import include, path, reverse
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tasks.admin_qa  # noqa: F401 - registers the QA admin before the admin urls are built
from sane_platform import views
from tasks.models import ConsensusBox
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401
from tests.platform.test_review import reviewed  # noqa: F401

urlpatterns = [
    path("", views.home, name="home"),
    path("admin/", admin.site.urls),
    path("review/", include("tasks.review_urls")),
]

pytestmark = [pytest.mark.django_db, pytest.mark.urls(__name__)]

FIELDS = ("frame", "x", "y", "z", "length", "width", "height", "yaw", "class_name", "track_id", "min_agreement")
VALUE = st.one_of(
    st.text(max_size=12),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "-1", "0", "3", "1e9", "Car", "\x00", "", " 2 ", "0x10"]),
    st.integers(min_value=-10**12, max_value=10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
FORM = st.dictionaries(st.sampled_from(FIELDS), VALUE, max_size=len(FIELDS))


def _state():
    return sorted((b.pk, b.accepted, b.class_name, b.track_id, tuple(b.as_array().round(6)))
                  for b in ConsensusBox.objects.all())


def test_review_forms_never_fail_on_input(admin_client, reviewed):
    task = reviewed["task"]
    box = ConsensusBox.objects.filter(report=reviewed["report"]).first()
    targets = [reverse("review:add_box", args=[task.pk]), reverse("review:fix_box", args=[box.pk]),
               reverse("review:accept_all", args=[task.pk])]
    statuses: dict[int, int] = {}

    @settings(max_examples=60, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(form=FORM, target=st.sampled_from(targets), as_json=st.booleans())
    def post(form, target, as_json):
        before = _state()
        extra = {"HTTP_ACCEPT": "application/json"} if as_json else {}
        res = admin_client.post(target, form, **extra)
        statuses[res.status_code] = statuses.get(res.status_code, 0) + 1
        assert res.status_code < 500, (target, form, res.content[:300])
        if res.status_code == 400:
            assert _state() == before, (target, form)

    post()
    assert sum(statuses.values()) >= 60 and 400 in statuses
