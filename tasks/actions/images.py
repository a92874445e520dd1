"""Reading a frame's stored camera images: the list the tools get, the bytes, and downscaled copies.

``image_content(row, width)`` answers the stored file as it is, or with ``width`` (64..4096) a JPEG no
wider than that (the aspect kept; never enlarged), made with Pillow once and then kept in Django's cache
(Redis when ``REDIS_URL`` is set, so every web process shares it) for ``RESIZED_CACHE_SECONDS``, keyed
by the image row, its stored file and the width. A width at or above the image's own width gives the
JPEG at full size, cached under the image's width, so at most one copy per useful width is kept.
"""

from __future__ import annotations

import io

from django.core.cache import cache
from django.core.files.storage import default_storage

from sane.errors import InputError
from tasks.models import Frame, FrameImage

MIN_WIDTH, MAX_WIDTH = 64, 4096
JPEG_QUALITY = 85
RESIZED_CACHE_SECONDS = 7 * 24 * 3600
IMAGE_MAX_AGE = 86400  # seconds: stored images never change
CACHE_CONTROL = f"private, max-age={IMAGE_MAX_AGE}"


def image_list(frame: Frame, url) -> list[dict]:
    """The frame's images as the tools get them: [{camera, width, height, projection (12),
    cam_from_lidar (16), url}] ([] when none); ``url(row)`` gives each image's address. Reads
    ``frame.images.all()`` so a ``prefetch_related("images")`` serves it."""
    return [{"camera": r.camera, "width": r.width, "height": r.height,
             "projection": [float(v) for v in r.projection], "cam_from_lidar": [float(v) for v in r.cam_from_lidar],
             "url": url(r)} for r in sorted(frame.images.all(), key=lambda r: r.camera)]


def find_image(frame: Frame, camera: str) -> FrameImage | None:
    return FrameImage.objects.filter(frame=frame, camera=camera).first()


def clean_width(raw) -> int | None:
    """The ``width`` query parameter: None when absent or empty, else an integer in 64..4096."""
    if raw is None or raw == "":
        return None
    text = str(raw).strip()
    if not (text.isascii() and text.isdigit()) or not MIN_WIDTH <= int(text) <= MAX_WIDTH:
        raise InputError(f"width must be a whole number of pixels from {MIN_WIDTH} to {MAX_WIDTH}, got {raw!r}")
    return int(text)


def _stored(row: FrameImage) -> bytes:
    with default_storage.open(row.file.name, "rb") as fh:
        return fh.read()


def _resized(data: bytes, width: int) -> bytes:
    from PIL import Image  # Pillow: only the processes serving a downscaled image pay for the import

    with Image.open(io.BytesIO(data)) as im:
        im = im.convert("RGB")
        if im.width > width:
            height = max(1, round(im.height * width / im.width))
            im = im.resize((width, height), Image.Resampling.LANCZOS)
        buf = io.BytesIO()
        im.save(buf, "JPEG", quality=JPEG_QUALITY, optimize=True)
        return buf.getvalue()


def image_etag(row: FrameImage) -> str:
    """The stored image's ETag (quoted); its downscaled copies add ``-w<width>``."""
    return f'"{row.pk}-{row.file.name.rsplit("/", 1)[-1]}-{row.byte_size}"'


def image_content(row: FrameImage, width: int | None = None) -> tuple[bytes, str, str]:
    """(bytes, content type, ETag) of the stored image, or of its JPEG no wider than ``width``. The endpoints
    serve the stored image itself through ``tasks.actions.media_urls`` (a signed URL, or streamed)."""
    tag = image_etag(row)[1:-1]
    if width is None:
        return _stored(row), row.content_type, f'"{tag}"'
    width = min(int(width), int(row.width))
    key = f"sane_image:{row.pk}:{row.file.name}:{row.byte_size}:w{width}"
    blob = cache.get(key)
    if blob is None:
        blob = _resized(_stored(row), width)
        cache.set(key, blob, RESIZED_CACHE_SECONDS)
    return blob, "image/jpeg", f'"{tag}-w{width}"'
