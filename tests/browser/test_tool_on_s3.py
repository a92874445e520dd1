"""The annotation tool on S3 storage (issue 20), headless Chromium: the scene (KITTI 0006, or the
synthetic street without the data) is stored in a bucket of a local S3 server (moto's server mode);
the tool loads a frame's points from the bucket through the signed URL the API hands it (the request
goes to the S3 host and carries no capability), draws the frame, and a one-click boxes the car."""

from __future__ import annotations

import gzip
from urllib.parse import urlsplit

import numpy as np
import pytest

from sane.iou import bev_iou
from tasks.models import AnnotationTask, Box
from tests.browser.test_annotation_tool import VIEWPORT, crowd_assignment, open_tool, simulated_click, state
from tests.platform.fixtures import stored_files
from tests.platform.s3_server import s3_bucket, s3_server  # noqa: F401

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


@pytest.fixture
def media_dir(s3_bucket, tmp_path, settings):  # noqa: F811
    """In place of the conftest's folder: the default storage is the bucket (``tool_scene`` imports
    into it); MEDIA_ROOT an empty folder that must stay empty."""
    media = tmp_path / "media"
    media.mkdir()
    settings.MEDIA_ROOT = str(media)
    return media


def test_tool_loads_points_from_the_bucket_and_one_clicks(chromium, live_server, tool_scene, media_dir,  # noqa: F811
                                                        s3_bucket):
    from workers.links import annotation_path

    s3_bucket.client.put_bucket_cors(Bucket=s3_bucket.name, CORSConfiguration={"CORSRules": [
        {"AllowedOrigins": [live_server.url], "AllowedMethods": ["GET", "HEAD"], "AllowedHeaders": ["*"],
         "MaxAgeSeconds": 600}]})
    scene = tool_scene.scene
    frame0 = scene.frames.get(index=0)
    assert frame0.payload_file.name in s3_bucket.keys()
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=0)
    assignment = crowd_assignment(task, "s3-1")
    errors: list[str] = []
    requests: list = []
    context = chromium.new_context(viewport=VIEWPORT)
    context.on("request", requests.append)
    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")

    # the frame's points came from the S3 host, by a signed URL, with no capability sent there
    bucket_host = urlsplit(s3_bucket.endpoint_url).netloc
    to_bucket = [r for r in requests if urlsplit(r.url).netloc == bucket_host]
    payloads = [r for r in to_bucket if frame0.payload_file.name in r.url and r.method == "GET"]
    assert payloads, [r.url for r in requests]
    assert all("Signature=" in r.url for r in payloads)
    for r in to_bucket:
        assert not any(h.lower() == "x-sane-capability" for h in r.all_headers()), r.url
    answered = [res for res in (r.response() for r in payloads) if res is not None and res.status == 200]
    stored = gzip.decompress(s3_bucket.read(frame0.payload_file.name))  # the browser sees them inflated
    assert answered and answered[0].body() in (stored, s3_bucket.read(frame0.payload_file.name))

    # and the tool drew them: the first render happened
    assert page.evaluate("saneTool.metrics.first_render_ms") is not None

    # one-click a car where the bird's-eye view shows it
    ref = tool_scene.car(0)
    at = page.evaluate("(p) => saneTool.project('bev', p[0], p[1], p[2])", simulated_click(frame0, ref))
    assert at["inside"]
    page.keyboard.press("c")
    page.mouse.click(at["x"], at["y"])
    page.wait_for_function("saneTool.state().boxes.length === 1", timeout=30_000)
    box = state(page)["boxes"][0]
    assert box["source"] == "one_click" and bev_iou(np.array(box["box"]), ref.as_array()) >= 0.5
    page.evaluate("saneTool.flush()")
    page.wait_for_function("saneTool.state().pending === 0", timeout=30_000)
    assert Box.objects.filter(assignment=assignment, deleted=False).count() == 1
    context.close()
    assert not errors, errors
    assert stored_files(media_dir) == []  # nothing on local disk
