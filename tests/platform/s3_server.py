"""An S3 server for tests (moto's, in a thread of the test process, on a free local port) and a bucket on it
that Django's default storage points at.

``s3_server`` (session): the endpoint URL, e.g. ``http://127.0.0.1:PORT``. ``s3_bucket`` (per test): a fresh
bucket there, ``settings.STORAGES["default"]`` switched to django-storages' ``S3Storage`` on it (Django
rebuilds ``default_storage`` when ``STORAGES`` changes, and again when the test ends); it yields an ``S3Bucket``
with a boto3 ``client`` and ``env()``, the environment that makes another process (a Celery worker, a live
server started apart) use the same bucket through ``sane_platform.settings``. Import both fixtures where they
are used: ``from tests.platform.s3_server import s3_bucket, s3_server  # noqa: F401``.
"""

from __future__ import annotations

import logging
import uuid
from dataclasses import dataclass

import pytest
from django.conf import settings as django_settings

REGION = "us-east-1"
ACCESS_KEY, SECRET_KEY = "sane-test-key", "sane-test-secret"  # moto takes any


@dataclass
class S3Bucket:
    name: str
    endpoint_url: str
    client: object  # boto3's S3 client, on the test server

    def env(self) -> dict:
        """The variables ``sane_platform.settings`` reads to store in this bucket."""
        return {"SANE_S3_BUCKET": self.name, "SANE_S3_ENDPOINT_URL": self.endpoint_url, "SANE_S3_REGION": REGION,
                "AWS_ACCESS_KEY_ID": ACCESS_KEY, "AWS_SECRET_ACCESS_KEY": SECRET_KEY}

    def keys(self) -> list[str]:
        """The bucket's object keys, sorted."""
        pages = self.client.get_paginator("list_objects_v2").paginate(Bucket=self.name)
        return sorted(obj["Key"] for page in pages for obj in page.get("Contents", []))

    def read(self, key: str) -> bytes:
        return self.client.get_object(Bucket=self.name, Key=key)["Body"].read()


def storage_config(bucket: S3Bucket) -> dict:
    """``STORAGES["default"]`` for the bucket: the options of ``sane_platform.settings`` with SANE_S3_BUCKET set."""
    return {"BACKEND": "storages.backends.s3.S3Storage", "OPTIONS": {
        "bucket_name": bucket.name, "endpoint_url": bucket.endpoint_url, "region_name": REGION,
        "access_key": ACCESS_KEY, "secret_key": SECRET_KEY, "location": "", "default_acl": None,
        "querystring_auth": True, "querystring_expire": django_settings.SANE_SIGNED_URL_SECONDS,
        "signature_version": "s3v4",
        "file_overwrite": False}}


@pytest.fixture(scope="session")
def s3_server():
    """moto's S3 server on a free port of 127.0.0.1, for the whole session: its endpoint URL."""
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # one log line a request otherwise
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    yield f"http://{host}:{port}"
    server.stop()


@pytest.fixture
def s3_bucket(s3_server, settings, monkeypatch):
    """A new, empty bucket on the test server, and the default storage on it for this test."""
    import boto3

    for key, value in {"AWS_ACCESS_KEY_ID": ACCESS_KEY, "AWS_SECRET_ACCESS_KEY": SECRET_KEY,
                       "AWS_DEFAULT_REGION": REGION}.items():
        monkeypatch.setenv(key, value)
    client = boto3.client("s3", endpoint_url=s3_server, region_name=REGION,
                          aws_access_key_id=ACCESS_KEY, aws_secret_access_key=SECRET_KEY)
    bucket = S3Bucket(f"sane-test-{uuid.uuid4().hex[:12]}", s3_server, client)
    client.create_bucket(Bucket=bucket.name)
    settings.STORAGES = {**django_settings.STORAGES, "default": storage_config(bucket)}
    yield bucket
