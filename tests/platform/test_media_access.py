"""Stored files are never public: /media/... answers 404 in every profile (DEBUG on included), and a
frame's points reach only those who may open it: its assignment's link or staff through the API, staff
through the review page's view."""

from __future__ import annotations

import importlib

import pytest
from django.contrib.auth import get_user_model
from django.test import Client
from django.urls import clear_url_caches, reverse
from rest_framework.test import APIClient

from tasks.actions.frames import ensure_payload
from tasks.models import Frame
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, api_sequence, make_assignment, scene, worker_client  # noqa: F401

pytestmark = pytest.mark.django_db


@pytest.fixture
def debug_urls(settings):
    """The URLconf as a development server (DEBUG on) builds it."""
    import sane_platform.urls

    settings.DEBUG = True
    importlib.reload(sane_platform.urls)
    clear_url_caches()
    yield
    settings.DEBUG = False
    importlib.reload(sane_platform.urls)
    clear_url_caches()


def _stored(frame: Frame) -> list[str]:
    """The frame's stored file names (points and payload), each there in media."""
    names = [frame.point_file.name, ensure_payload(frame)]
    return names


def test_media_is_not_served_even_in_debug(scene, media_dir, debug_urls):
    frame = Frame.objects.order_by("index").first()
    names = _stored(frame)
    assert any(n.startswith("points/") for n in names)
    staff = get_user_model().objects.create_user("boss", password="pw-12345678", is_staff=True)
    logged_in = Client()
    logged_in.force_login(staff)
    for name in names:
        assert (media_dir / name).is_file()
        for client in (Client(), logged_in):
            res = client.get(f"/media/{name}")
            assert res.status_code == 404, (name, res.status_code)
    assert Client().get("/media/").status_code == 404


def test_points_go_through_the_api_to_the_link_only(scene):
    a = make_assignment(scene)
    other = make_assignment(scene, worker="w2")
    res = worker_client(a).get(api(a, "frames/0/points"))
    assert res.status_code == 200 and res["Content-Type"] == "application/octet-stream" and len(res.getvalue()) > 100
    assert APIClient().get(api(a, "frames/0/points")).status_code in (401, 403)
    assert worker_client(other).get(api(a, "frames/0/points")).status_code == 403


def test_review_points_are_staff_only(scene):
    frame = Frame.objects.order_by("index").first()
    url = reverse("review:frame_points", args=[frame.pk])
    res = Client().get(url)
    assert res.status_code == 302 and "/admin/login/" in res["Location"]
    User = get_user_model()
    crowd = Client()
    crowd.force_login(User.objects.create_user("crowd", password="pw-12345678"))
    assert crowd.get(url).status_code == 302
    staff = Client()
    staff.force_login(User.objects.create_user("boss", password="pw-12345678", is_staff=True))
    res = staff.get(url)
    assert res.status_code == 200 and len(res.getvalue()) > 100
