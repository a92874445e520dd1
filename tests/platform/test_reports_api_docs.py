"""The API documentation page works offline: Swagger UI comes from drf-spectacular-sidecar's static
files (a pinned package), never from a CDN."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from urllib.parse import urlsplit

import pytest
from django.conf import settings
from django.contrib.staticfiles import finders
from django.urls import reverse


class _Refs(HTMLParser):
    """Every URL the page makes the browser load: script src, link href, img src."""

    def __init__(self):
        super().__init__()
        self.urls: list[tuple[str, str]] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            if a.get(key) and tag in ("script", "link", "img", "iframe"):
                self.urls.append((tag, a[key]))


@pytest.mark.django_db
def test_api_docs_load_swagger_ui_from_local_static_files(client):
    res = client.get(reverse("api-docs"))
    assert res.status_code == 200
    html = res.content.decode()
    refs = _Refs()
    refs.feed(html)
    tags = [tag for tag, _ in refs.urls]
    assert tags.count("script") >= 2 and "link" in tags  # the bundle, the preset, the stylesheet
    static_url = "/" + settings.STATIC_URL.strip("/") + "/"
    for tag, url in refs.urls:
        parts = urlsplit(url)
        assert not parts.scheme and not parts.netloc, f"{tag} loads {url} from another site"
        if parts.path.startswith(static_url):
            name = parts.path[len(static_url):]
            assert name.startswith("drf_spectacular_sidecar/"), url
            assert finders.find(name), f"{url} is not a static file"
        else:
            assert client.get(url).status_code == 200, url  # e.g. the page's own script
    assert not re.search(r"https?://(cdn|unpkg|fastly)\.", html)  # no CDN in inline script either
    assert '"validatorUrl": null' in html  # and no call home to the online validator


def test_sidecar_is_pinned_and_installed():
    assert "drf_spectacular_sidecar" in settings.INSTALLED_APPS
    for key in ("SWAGGER_UI_DIST", "SWAGGER_UI_FAVICON_HREF", "REDOC_DIST"):
        assert settings.SPECTACULAR_SETTINGS[key] == "SIDECAR"
    from tests.conftest import ROOT

    assert re.search(r'"drf-spectacular-sidecar==[\d.]+"', (ROOT / "pyproject.toml").read_text())
    assert finders.find("drf_spectacular_sidecar/redoc/bundles/redoc.standalone.js")
