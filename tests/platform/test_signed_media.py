"""A frame's files reach the browser after the same access check in both storages: with S3 as a short-lived
signed URL of the bucket (a 307 to it, or JSON for the tools) and never through Django; with local storage
streamed (FileResponse). ETags and caching hold in both; the downscaled image stays Django's."""

from __future__ import annotations

import gzip
import io
import urllib.parse
import urllib.request

import pytest
from django.core.files import File
from django.core.files.storage import FileSystemStorage
from django.core.management import call_command
from django.test import RequestFactory
from django.urls import reverse
from PIL import Image
from rest_framework.test import APIClient
from storages.backends.s3 import S3Storage

from sane.payload import decode_payload
from tasks.actions import media_urls
from tasks.actions.frames import ensure_payload, load_frame_points
from tasks.models import Scene
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.image_scenes import HEIGHT, WIDTH, json_scene
from tests.platform.s3_server import s3_bucket, s3_server  # noqa: F401
from tests.platform.test_api import api, make_assignment, worker_client

pytestmark = pytest.mark.django_db
TOOL_ACCEPT = "application/json, application/octet-stream;q=0.9"  # what static/common/api.js sends


def _scene(tmp_path) -> Scene:
    """The two-frame camera scene (400 points and one PNG a frame), stored in the current default storage."""
    call_command("import_scenes", "--project", "p", str(json_scene(tmp_path / "scene")), verbosity=0)
    return Scene.objects.get()


def _bucket_get(url: str):
    """A plain GET of a signed URL, as the browser makes it (no cookie, no custom header): (bytes, headers)."""
    with urllib.request.urlopen(url, timeout=10) as res:  # noqa: S310 (the test's own S3 server)
        return res.read(), res.headers


@pytest.fixture
def signs(monkeypatch):
    """Counts the signed URLs the storage hands out."""
    calls = []
    real = S3Storage.url
    monkeypatch.setattr(S3Storage, "url", lambda self, *a, **k: calls.append(a) or real(self, *a, **k))
    return calls


@pytest.fixture
def s3_scene(tmp_path, s3_bucket):  # noqa: F811
    assert media_urls.can_sign()
    return _scene(tmp_path), s3_bucket


@pytest.fixture
def local_scene(tmp_path, media_dir):  # noqa: F811
    assert not media_urls.can_sign()
    return _scene(tmp_path)


def _max_age(res) -> int:
    return int(res["Cache-Control"].split("max-age=")[1])


# --- S3: the points endpoint ------------------------------------------------------------------------------

def test_s3_points_redirect_to_a_signed_url_and_carry_no_bytes(s3_scene, signs):
    scene, bucket = s3_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    frame = scene.frames.get(index=0)
    res = worker_client(a).get(api(a, "frames/0/points"))
    assert res.status_code == 307 and res["X-Sane-Storage"] == "signed" and res["Vary"] == "Accept"
    assert len(res.content) < 1024 and res["X-Sane-Points"] == str(frame.point_count)
    frame.refresh_from_db()
    stored = bucket.read(frame.payload_file.name)
    assert stored[:2] == b"\x1f\x8b" and stored not in res.content and len(signs) == 1
    url = urllib.parse.urlsplit(res["Location"])
    query = urllib.parse.parse_qs(url.query)
    assert f"{url.scheme}://{url.netloc}" == bucket.endpoint_url
    assert url.path == f"/{bucket.name}/{frame.payload_file.name}"
    assert query["X-Amz-Expires"] == ["300"] and "X-Amz-Signature" in query
    # cached for no longer than the URL has 30 s left; the ETag: the file's, with the URL's expiry
    assert res["Cache-Control"] == "private, max-age=270"
    tag = f'"{frame.pk}-{frame.payload_file.name.rsplit("/", 1)[-1]}-{frame.payload_bytes}'
    assert res["ETag"].startswith(tag + "-exp")
    body, headers = _bucket_get(res["Location"])
    assert body == stored and headers["Content-Type"] == "application/octet-stream"
    assert decode_payload(body).shape[0] == frame.point_count


def test_s3_points_as_json_for_the_tools(s3_scene):
    scene, bucket = s3_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    res = worker_client(a).get(api(a, "frames/1/points"), HTTP_ACCEPT=TOOL_ACCEPT)
    assert res.status_code == 200 and res["Content-Type"] == "application/json" and res["X-Sane-Storage"] == "signed"
    data = res.json()
    frame = scene.frames.get(index=1)
    assert set(data) == {"url", "expires_in", "etag", "bytes"} and data["expires_in"] == 300
    assert data["bytes"] == frame.payload_bytes and res["ETag"].startswith(data["etag"][:-1] + "-exp")
    body, _ = _bucket_get(data["url"])
    assert body == bucket.read(frame.payload_file.name) and len(body) == data["bytes"]
    # octet-stream first (or only */*) is the redirect
    for accept in ("application/octet-stream, application/json;q=0.5", "*/*"):
        assert worker_client(a).get(api(a, "frames/1/points"), HTTP_ACCEPT=accept).status_code == 307


def test_s3_not_modified_signs_nothing_and_a_stale_url_is_signed_anew(s3_scene, signs):
    scene, _ = s3_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    c = worker_client(a)
    url = api(a, "frames/0/points")
    first = c.get(url, HTTP_ACCEPT=TOOL_ACCEPT)
    assert len(signs) == 1
    # the cached answer's URL is good for minutes yet: 304, cached for what it has left less 30 s
    again = c.get(url, HTTP_ACCEPT=TOOL_ACCEPT, HTTP_IF_NONE_MATCH=first["ETag"])
    assert again.status_code == 304 and again["ETag"] == first["ETag"] and 260 <= _max_age(again) <= 270
    # a client holding the bytes (the file's own ETag): 304 too
    held = c.get(url, HTTP_IF_NONE_MATCH=first.json()["etag"])
    assert held.status_code == 304 and held["ETag"] == first.json()["etag"]
    assert len(signs) == 1
    # a URL about to expire (or another file's tag): a fresh answer, signed anew
    stale = first.json()["etag"][:-1] + '-exp1"'
    fresh = c.get(url, HTTP_ACCEPT=TOOL_ACCEPT, HTTP_IF_NONE_MATCH=stale)
    assert fresh.status_code == 200 and fresh.json()["url"] and len(signs) == 2
    assert c.get(url, HTTP_IF_NONE_MATCH='"1-other-9"').status_code == 307 and len(signs) == 3


def test_s3_points_are_refused_as_before(s3_scene, signs):
    scene, _ = s3_scene
    mine = make_assignment(scene, start=0, end=1, gold=())
    theirs = make_assignment(scene, start=0, end=1, worker="w2", gold=())
    url = api(mine, "frames/0/points")
    assert worker_client(theirs).get(url, HTTP_ACCEPT=TOOL_ACCEPT).status_code == 403
    assert APIClient().get(url).status_code in (401, 403)
    assert worker_client(mine).get(api(mine, "frames/5/points")).status_code == 404
    assert signs == []


def test_signed_url_lifetime_is_the_setting(s3_scene, settings):
    scene, _ = s3_scene
    settings.SANE_SIGNED_URL_SECONDS = 120
    a = make_assignment(scene, start=0, end=1, gold=())
    res = worker_client(a).get(api(a, "frames/0/points"), HTTP_ACCEPT=TOOL_ACCEPT)
    query = urllib.parse.parse_qs(urllib.parse.urlsplit(res.json()["url"]).query)
    assert res.json()["expires_in"] == 120 and query["X-Amz-Expires"] == ["120"] and _max_age(res) == 90


# --- S3: the review's points and the images --------------------------------------------------------------

def test_s3_review_points_are_signed_for_staff_only(s3_scene, admin_client, client, django_user_model, signs):
    scene, bucket = s3_scene
    frame = scene.frames.get(index=0)
    url = reverse("review:frame_points", args=[frame.pk])
    client.force_login(django_user_model.objects.create_user("someone", password="x"))
    assert client.get(url).status_code == 302 and signs == []
    res = admin_client.get(url)
    assert res.status_code == 307 and res["Cache-Control"] == "private, max-age=270" and len(res.content) < 1024
    frame.refresh_from_db()
    assert _bucket_get(res["Location"])[0] == bucket.read(frame.payload_file.name)
    data = admin_client.get(url, HTTP_ACCEPT=TOOL_ACCEPT).json()
    assert _bucket_get(data["url"])[0] == bucket.read(frame.payload_file.name)
    assert admin_client.get(url, HTTP_IF_NONE_MATCH=data["etag"]).status_code == 304


def test_s3_images_are_signed_and_the_downscaled_one_stays_django_s(s3_scene, admin_client, signs):
    scene, bucket = s3_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    c = worker_client(a)
    row = scene.frames.get(index=0).images.get()
    url = reverse("tasks:api-frame-image", args=[a.pk, 0, "CAM_FRONT"])
    res = c.get(url)
    assert res.status_code == 307 and res["X-Sane-Storage"] == "signed" and res["X-Content-Type-Options"] == "nosniff"
    body, headers = _bucket_get(res["Location"])
    assert body == bucket.read(row.file.name) and headers["Content-Type"] == "image/png"
    data = c.get(url, HTTP_ACCEPT=TOOL_ACCEPT).json()
    assert data["bytes"] == row.byte_size and _bucket_get(data["url"])[0] == body
    assert c.get(url, HTTP_IF_NONE_MATCH=data["etag"]).status_code == 304
    small = c.get(url + "?width=100", HTTP_ACCEPT=TOOL_ACCEPT)
    assert small.status_code == 200 and small["Content-Type"] == "image/jpeg" and "X-Sane-Storage" not in small
    assert Image.open(io.BytesIO(small.content)).width == 100
    assert worker_client(make_assignment(scene, start=0, end=1, worker="w2", gold=())).get(url).status_code == 403
    review = admin_client.get(reverse("review:frame_image", args=[row.frame_id, "CAM_FRONT"]))
    assert review.status_code == 307 and _bucket_get(review["Location"])[0] == body
    assert len(signs) == 3


# --- local storage: streamed -------------------------------------------------------------------------------

def test_local_points_are_streamed_with_etag(local_scene, media_dir, admin_client):  # noqa: F811
    scene = local_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    c = worker_client(a)
    frame = scene.frames.get(index=0)
    url = api(a, "frames/0/points")
    for accept in ("", TOOL_ACCEPT):  # the tools' Accept changes nothing here
        res = c.get(url, HTTP_ACCEPT=accept) if accept else c.get(url)
        assert res.status_code == 200 and res.streaming and res["X-Sane-Storage"] == "local"
        frame.refresh_from_db()
        body = res.getvalue()
        assert body == (media_dir / frame.payload_file.name).read_bytes() and int(res["Content-Length"]) == len(body)
        assert res["Content-Type"] == "application/octet-stream" and res["Cache-Control"] == "private, max-age=86400"
        assert res["ETag"] == f'"{frame.pk}-{frame.payload_file.name.rsplit("/", 1)[-1]}-{frame.payload_bytes}"'
        assert gzip.decompress(body) and res["X-Sane-Points"] == str(frame.point_count)
    assert c.get(url, HTTP_IF_NONE_MATCH=res["ETag"]).status_code == 304
    review = admin_client.get(reverse("review:frame_points", args=[frame.pk]))
    assert review.streaming and review.getvalue() == body and review["Cache-Control"] == "private, max-age=3600"
    assert admin_client.get(reverse("review:frame_points", args=[frame.pk]),
                            HTTP_IF_NONE_MATCH=review["ETag"]).status_code == 304


def test_local_image_is_streamed(local_scene, media_dir):  # noqa: F811
    scene = local_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    row = scene.frames.get(index=1).images.get()
    res = worker_client(a).get(api(a, "frames/1/images/CAM_FRONT/"), HTTP_ACCEPT=TOOL_ACCEPT)
    assert res.status_code == 200 and res.streaming and res["Content-Type"] == "image/png"
    body = res.getvalue()
    assert body == (media_dir / row.file.name).read_bytes() and int(res["Content-Length"]) == row.byte_size
    assert Image.open(io.BytesIO(body)).size == (WIDTH, HEIGHT)


def test_the_view_reads_no_whole_file(local_scene, monkeypatch):
    """The points and image views hand the open file to FileResponse: nothing reads it whole."""
    scene = local_scene
    a = make_assignment(scene, start=0, end=1, gold=())
    frame = scene.frames.get(index=0)
    ensure_payload(frame)
    load_frame_points(frame)  # the context prefetch may read points; the payload is what is checked
    reads = []

    class Counted(File):
        def read(self, size=-1):
            reads.append(size)
            return super().read(size)

    real_open = FileSystemStorage._open
    monkeypatch.setattr(FileSystemStorage, "_open",
                        lambda self, name, mode="rb": Counted(real_open(self, name, mode).file))
    res = worker_client(a).get(api(a, "frames/0/points"))
    assert reads == []  # nothing read before the response streams
    assert res.getvalue() and all(size > 0 for size in reads)  # then read in blocks


# --- the rules ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("accept", "json"), [
    ("", False), ("*/*", False), ("application/json", True), (TOOL_ACCEPT, True),
    ("application/octet-stream, application/json", False), ("application/octet-stream;q=0.5, application/json", True),
    ("application/json;q=0", False), ("text/html, application/json;q=0.9", False), ("application/json;q=x", False),
])
def test_wants_json(accept, json):
    request = RequestFactory().get("/", HTTP_ACCEPT=accept)
    assert media_urls.wants_json(request) is json


def test_only_a_signing_s3_storage_signs():
    assert not media_urls.can_sign(FileSystemStorage())
    assert media_urls.can_sign(S3Storage(bucket_name="b", querystring_auth=True))
    assert not media_urls.can_sign(S3Storage(bucket_name="b", querystring_auth=False))
    assert not media_urls.can_sign(S3Storage(bucket_name="b", custom_domain="cdn.example.org"))
