"""Limits of the tool's costly endpoints: a track request carries at most SANE_TRACK_MAX_BOXES boxes
past SANE_TRACK_MAX_OBSTACLES obstacles (a 400 at once, before any work), and one-click, tracking
and sync are rate-limited per capability link and per user (429 with detail and Retry-After)."""

from __future__ import annotations

import time

import pytest
from django.contrib.auth import get_user_model
from django.core.cache import cache
from rest_framework.test import APIClient

from tasks.api.throttles import caller_key
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, api_sequence, make_assignment, scene, worker_client  # noqa: F401

pytestmark = pytest.mark.django_db

BOX = [12.0, 3.0, -0.9, 3.5, 1.5, 1.4, 0.3]


def _boxes(n):
    return [{"track_id": i + 1, "box": [BOX[0] + 4.0 * (i % 40), BOX[1] + 4.0 * (i // 40), *BOX[2:]]}
            for i in range(n)]


@pytest.fixture
def tight(settings):
    cache.clear()
    settings.SANE_API_RATES = {"oneclick": "1/min", "track": "1/min", "sync": "1/min"}
    yield settings
    cache.clear()


def test_the_settings_are_generous_and_keyed_per_link(settings):
    rates = settings.SANE_API_RATES
    assert rates["oneclick"] == "120/min" and rates["track"] == "60/min" and rates["sync"] == "360/min"
    assert settings.SANE_TRACK_MAX_BOXES == 200 and settings.SANE_TRACK_MAX_OBSTACLES == 200
    assert settings.CACHES["default"]["BACKEND"].endswith(("RedisCache", "LocMemCache"))


def test_a_2000_box_track_request_is_refused_at_once(scene):
    a = make_assignment(scene)
    c = worker_client(a)
    for body, word in (({"method": "guided", "boxes": _boxes(2000)}, "boxes"),
                       ({"method": "guided", "boxes": _boxes(2), "obstacles": [BOX] * 2000}, "obstacles")):
        started = time.perf_counter()
        res = c.post(api(a, "frames/0/track/"), body, format="json")
        took = time.perf_counter() - started
        assert res.status_code == 400, res.content
        assert "200" in str(res.json()) and word in str(res.json())
        assert took < 3.0, f"refused after {took:.1f} s"
    # the limit itself passes: 200 boxes (copy) and 200 obstacles
    res = c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": _boxes(200), "obstacles": [BOX] * 200},
                 format="json")
    assert res.status_code == 200, res.content
    assert len(res.json()["boxes"]) == 200


def test_track_caps_come_from_the_settings(scene, settings):
    settings.SANE_TRACK_MAX_BOXES = 2
    a = make_assignment(scene)
    c = worker_client(a)
    assert c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": _boxes(2)}, format="json").status_code == 200
    res = c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": _boxes(3)}, format="json")
    assert res.status_code == 400 and "at most 2 boxes" in res.json()["detail"]


@pytest.mark.parametrize("path,body", [
    ("frames/0/track/", {"method": "copy", "boxes": _boxes(1)}),
    ("sync/", {"ops": [], "events": []}),
    ("frames/0/oneclick/", {"click": [12.0, 3.0, -0.5]}),
])
def test_a_tight_rate_answers_429_per_link(scene, tight, path, body):
    a, b = make_assignment(scene, worker="w1"), make_assignment(scene, worker="w2")
    ca, cb = worker_client(a), worker_client(b)
    first = ca.post(api(a, path), body, format="json")
    assert first.status_code == 200, first.content
    second = ca.post(api(a, path), body, format="json")
    assert second.status_code == 429, second.content
    assert second["Content-Type"].startswith("application/json") and "throttled" in second.json()["detail"]
    assert 1 <= int(second["Retry-After"]) <= 60
    # another link has its own budget
    assert cb.post(api(b, path), body, format="json").status_code == 200


def test_one_click_refit_and_height_share_a_budget_and_other_endpoints_have_none(scene, tight):
    a = make_assignment(scene)
    c = worker_client(a)
    assert c.post(api(a, "frames/0/refit/"), {"box": BOX}, format="json").status_code == 200
    assert c.post(api(a, "frames/0/estimate-height/"), {"box": BOX}, format="json").status_code == 429
    for _ in range(3):  # unthrottled reads and box writes
        assert c.get(api(a)).status_code == 200
        assert c.get(api(a, "boxes/")).status_code == 200


def test_staff_are_limited_per_user(scene, tight):
    User = get_user_model()
    one = User.objects.create_user("staff1", password="pw-12345678", is_staff=True)
    two = User.objects.create_user("staff2", password="pw-12345678", is_staff=True)
    a = make_assignment(scene, worker=None, user=one)
    c1, c2 = APIClient(), APIClient()
    c1.force_authenticate(one)
    c2.force_authenticate(two)
    body = {"method": "copy", "boxes": _boxes(1)}
    assert c1.post(api(a, "frames/0/track/"), body, format="json").status_code == 200
    assert c1.post(api(a, "frames/0/track/"), body, format="json").status_code == 429
    assert c2.post(api(a, "frames/0/track/"), body, format="json").status_code == 200


def test_an_empty_rate_turns_the_limit_off(scene, tight):
    tight.SANE_API_RATES = {"track": ""}
    a = make_assignment(scene)
    c = worker_client(a)
    for _ in range(5):
        assert c.post(api(a, "frames/0/track/"), {"method": "copy", "boxes": _boxes(1)},
                      format="json").status_code == 200


def test_caller_key_names_the_link_or_the_user():
    class R:
        auth = None

        class user:  # noqa: N801 - a stand-in
            is_authenticated = False

    assert caller_key(R()) is None
