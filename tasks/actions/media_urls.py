"""How a stored file (a frame's point payload, a camera image) reaches the browser, after the view's access check.

Where the default storage can sign URLs (S3 or compatible: django-storages' ``S3Storage`` with signed query
strings, ``can_sign``), Django never carries the bytes: it answers ``307 Temporary Redirect`` to a URL of the
bucket signed for ``SANE_SIGNED_URL_SECONDS`` (default 300), or, when the request prefers JSON (the tools send
``Accept: application/json, application/octet-stream;q=0.9``), ``200 {"url", "expires_in", "etag", "bytes"}``.
Either answer says ``X-Sane-Storage: signed`` and ``Vary: Accept`` and may be cached privately for at most the
lifetime less ``MARGIN_SECONDS`` (so a cached URL has that long left when it is used). Its ETag is the
file's own with the URL's expiry added (``"<tag>-exp<unix time>"``): a client revalidating a cached answer
gets 304 only while the URL it holds is still good for ``MARGIN_SECONDS``, else a freshly signed one; a
client holding the bytes (the file's own ETag) gets 304 as always. No 304 signs anything.

Elsewhere (the local file system) the file is streamed (``FileResponse``, Content-Length set, never read
whole into memory), with the file's ETag and the caller's caching; a matching ``If-None-Match`` gets 304.
"""

from __future__ import annotations

import time

from django.conf import settings
from django.core.files.storage import default_storage
from django.http import FileResponse, HttpResponse, HttpResponseNotModified, JsonResponse

from tasks.actions.frames import ensure_payload
from tasks.actions.images import IMAGE_MAX_AGE, image_etag

MARGIN_SECONDS = 30
STORAGE_HEADER = "X-Sane-Storage"
_EXPIRY = "-exp"


def signed_url_seconds() -> int:
    return int(getattr(settings, "SANE_SIGNED_URL_SECONDS", 300))


def can_sign(storage=None) -> bool:
    """Whether ``storage`` (the default storage) hands out signed, expiring URLs: django-storages' S3Storage
    with ``querystring_auth`` (and no unsigned custom domain). The one place this is decided."""
    storage = default_storage if storage is None else storage
    try:
        from storages.backends.s3 import S3Storage  # boto3 behind it: loaded only where the check runs
    except ImportError:  # django-storages without boto3: nothing can sign
        return False
    if not isinstance(storage, S3Storage) or not storage.querystring_auth:
        return False
    return not storage.custom_domain or bool(storage.cloudfront_signer)


def wants_json(request) -> bool:
    """Whether the request's Accept puts ``application/json`` first (the highest q; the first listed on a tie)."""
    best, best_q = None, 0.0
    for item in request.headers.get("Accept", "").split(","):
        kind, *params = [part.strip() for part in item.split(";")]
        q = 1.0
        for param in params:
            key, _, value = param.partition("=")
            if key.strip() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        if kind and q > best_q:
            best, best_q = kind.lower(), q
    return best == "application/json"


def _expiry(sent: str, etag: str) -> int | None:
    """The URL expiry a signed answer's ETag ``sent`` names, when it is one for this file (ETag ``etag``)."""
    stem = etag[:-1] + _EXPIRY
    digits = sent[len(stem):-1]
    return int(digits) if sent.startswith(stem) and sent.endswith('"') and digits.isdigit() else None


def _not_modified(request, etag: str, signing: bool, now: int) -> tuple[str, int] | None:
    """(the matching ETag sent, seconds its URL has left) when ``If-None-Match`` holds, else None."""
    for sent in (tag.strip() for tag in request.headers.get("If-None-Match", "").split(",")):
        if sent == etag:
            return sent, signed_url_seconds()
        expiry = _expiry(sent, etag) if signing else None
        if expiry is not None and expiry - now >= MARGIN_SECONDS:
            return sent, expiry - now
    return None


def media_response(request, name: str, *, content_type: str, etag: str, max_age: int, size: int,
                   headers: dict | None = None) -> HttpResponse:
    """The answer for the stored file ``name`` (its ETag ``etag``, quoted; ``size`` bytes): 304, a signed URL
    (redirect or JSON, see the module) or the streamed bytes. ``headers`` go on every answer but a 304."""
    signing, now = can_sign(), int(time.time())
    held = _not_modified(request, etag, signing, now)
    if held is not None:
        response = HttpResponseNotModified()
        response["ETag"] = held[0]
        if signing:
            _signed_headers(response, max_age, held[1])
        else:
            response["Cache-Control"] = f"private, max-age={max_age}"
        return response
    if signing:
        response = _signed(request, name, content_type=content_type, etag=etag, max_age=max_age, size=size, now=now)
    else:
        response = FileResponse(default_storage.open(name, "rb"), content_type=content_type,
                                filename=name.rsplit("/", 1)[-1])
        response["ETag"] = etag
        response["Cache-Control"] = f"private, max-age={max_age}"
        response[STORAGE_HEADER] = "local"
    for key, value in (headers or {}).items():
        response[key] = value
    return response


def _signed_headers(response, max_age: int, left: int) -> None:
    """Cached no longer than the URL it carries has ``MARGIN_SECONDS`` left."""
    response["Cache-Control"] = f"private, max-age={max(0, min(max_age, left - MARGIN_SECONDS))}"
    response["Vary"] = "Accept"
    response[STORAGE_HEADER] = "signed"


def _signed(request, name, *, content_type, etag, max_age, size, now) -> HttpResponse:
    lifetime = signed_url_seconds()
    # the bucket answers with the file's type and the caller's caching, whatever the object's metadata says
    url = default_storage.url(name, parameters={"ResponseContentType": content_type,
                                                "ResponseCacheControl": f"private, max-age={max_age}"},
                              expire=lifetime)
    if wants_json(request):
        response = JsonResponse({"url": url, "expires_in": lifetime, "etag": etag, "bytes": int(size)})
    else:
        response = HttpResponse(status=307)
        response["Location"] = url
    response["ETag"] = f'{etag[:-1]}{_EXPIRY}{now + lifetime}"'
    _signed_headers(response, max_age, lifetime)
    return response


def payload_response(request, frame, max_age: int) -> HttpResponse:
    """A frame's gzip point payload (made first if it is not stored yet); ``X-Sane-Points`` its point count."""
    name = ensure_payload(frame)
    etag = f'"{frame.pk}-{name.rsplit("/", 1)[-1]}-{frame.payload_bytes}"'
    return media_response(request, name, content_type="application/octet-stream", etag=etag, max_age=max_age,
                          size=frame.payload_bytes, headers={"X-Sane-Points": str(frame.point_count)})


def image_file_response(request, row) -> HttpResponse:
    """A camera image's stored file as it is (``tasks.models.FrameImage`` row)."""
    return media_response(request, row.file.name, content_type=row.content_type, etag=image_etag(row),
                          max_age=IMAGE_MAX_AGE, size=row.byte_size, headers={"X-Content-Type-Options": "nosniff"})
