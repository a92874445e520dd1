"""S3 end to end (issue 20): a KITTI scene (sequence 0006 where the real data is, else a synthetic one)
imported into a bucket of a local S3 server (moto's server mode, started by the test run), precomputed
by a real Celery worker configured for S3 through its environment alone, and a frame fetched through
the live server's API by way of its signed URL: the bytes are the stored object's and the payload the
local path makes, the bucket holds every file under its prefix, and local media stayed empty."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from django.conf import settings

from sane.payload import decode_payload, encode_payload
from tasks.actions import annotation as act
from tasks.actions.frames import load_frame_points
from tasks.models import Proposal, Scene
from tests.platform.fixtures import import_test_scenes, stored_files, worker_database_url
from tests.platform.s3_server import s3_bucket, s3_server  # noqa: F401
from tests.platform.test_api import api_sequence, capability, make_assignment  # noqa: F401
from tests.platform.test_precompute import _send, _wait_ready

pytestmark = [pytest.mark.celery_worker, pytest.mark.django_db(transaction=True)]

PREFIXES = ("points", "payloads", "segmentation", "contexts")  # what import and precompute store per scene


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *args, **kwargs):
        return None  # a 3xx comes back as an HTTPError, its Location unfollowed


def _get(url: str, headers: dict | None = None, follow: bool = True):
    """(status, headers, body) of a GET; ``follow=False`` answers a redirect as it is."""
    opener = urllib.request.build_opener(*(() if follow else (_NoRedirect,)))
    try:
        with opener.open(urllib.request.Request(url, headers=headers or {}), timeout=30) as res:
            return res.status, res.headers, res.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers, exc.read()


def _post(url: str, body: dict, headers: dict):
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={**headers, "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as res:
        return res.status, json.loads(res.read())


@pytest.fixture
def s3_media(s3_bucket, tmp_path, settings):  # noqa: F811
    """The test process (and the live server's thread) on the bucket (``s3_bucket``); MEDIA_ROOT an empty
    folder that must stay empty."""
    media = tmp_path / "media"
    media.mkdir()
    settings.MEDIA_ROOT = str(media)
    return media


def test_kitti_scene_on_s3_end_to_end(api_sequence, s3_bucket, s3_media, celery_worker_factory,  # noqa: F811
                                      client_app, live_server):
    act.clear_context_cache()
    import_test_scenes(api_sequence, "p", frames=5)
    scene = Scene.objects.get()
    assert scene.frame_count == 5
    # the worker knows the bucket from its environment only, as a deployment configures it
    celery_worker_factory(env={"DATABASE_URL": worker_database_url(), "MEDIA_ROOT": str(s3_media),
                               "CELERY_VISIBILITY_TIMEOUT": "8", **s3_bucket.env()})
    _send(client_app, scene).get(timeout=300)
    scene = _wait_ready(scene.pk)
    assert scene.status == Scene.Status.READY, scene.status_message
    assert Proposal.objects.filter(frame__scene=scene, kind=Proposal.Kind.AUTO).count() >= scene.frame_count
    frames = list(scene.frames.order_by("index"))
    assert all(f.segmentation_file for f in frames)

    # every stored file is in the bucket under its prefix, by the name the database holds
    keys = set(s3_bucket.keys())
    for prefix in PREFIXES:
        under = {k for k in keys if k.startswith(f"{prefix}/scene-{scene.pk}/")}
        assert len(under) >= scene.frame_count, (prefix, sorted(keys))
    for f in frames:
        for name in (f.point_file.name, f.payload_file.name, f.segmentation_file.name):
            assert name in keys

    # a frame through the API: a short redirect to a signed bucket URL, no bytes through the web process
    a = make_assignment(scene)
    headers = {"X-Sane-Capability": capability(a)}
    api = f"{live_server.url}/api/assignments/{a.pk}/frames/1/points"
    status, answer, body = _get(api, headers, follow=False)
    assert status == 307 and len(body) < 1024, (status, body[:200])
    signed = answer["Location"]
    bucket = urlsplit(s3_bucket.endpoint_url)
    assert urlsplit(signed).netloc == bucket.netloc and "Signature=" in signed
    status, _, blob = _get(signed)  # no capability: the signature is the permission
    assert status == 200
    frame = frames[1]
    assert blob == s3_bucket.read(frame.payload_file.name)
    assert blob == encode_payload(load_frame_points(frame))[0]  # the payload the local path makes
    points = decode_payload(blob)
    assert points.shape[0] == frame.point_count
    np.testing.assert_allclose(points[:, :3], load_frame_points(frame)[:, :3], atol=0.0026)
    # the JSON form (what the tool asks for) names the same object
    status, _, body = _get(api, {**headers, "Accept": "application/json"}, follow=False)
    assert status == 200 and len(body) < 1024
    status, _, again = _get(json.loads(body)["url"])
    assert status == 200 and again == blob
    # short-lived (moto checks no signatures, so expiry is checked on the URL itself)
    expires = int(parse_qs(urlsplit(signed).query)["X-Amz-Expires"][0])
    assert 0 < expires <= settings.SANE_SIGNED_URL_SECONDS

    # one-click on the frame loads its stored context from the bucket
    ref = frame.reference_boxes.filter(class_name="Car").first()
    if ref is not None:
        status, box = _post(f"{live_server.url}/api/assignments/{a.pk}/frames/1/oneclick/",
                            {"click": [ref.x, ref.y, ref.z]}, headers)
        assert status == 200 and box

    assert stored_files(s3_media) == []  # nothing landed on local disk, in the test process or the worker
