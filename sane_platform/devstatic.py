"""Compressed static files for the development servers (``runserver``, the tests' live server).

In production WhiteNoise serves ``collectstatic``'s files and their gzip copies
(``CompressedStaticFilesStorage``), so the browser gets three.js (2.1 MB as npm ships it, with no
minified build since three r1xx) as about 430 kB. The development servers serve static files with
Django's ``StaticFilesHandler``, which runs no middleware (so ``GZipMiddleware`` never sees them):
it serves what the staticfiles finders find, and ``django.views.static.serve`` takes the
Content-Type and Content-Encoding from that file's name. :class:`GzipFinder`, first in
``STATICFILES_FINDERS`` outside production, answers a text file (JavaScript, CSS, JSON, SVG) with a
gzip copy named ``<name>.gz``, so it goes out as ``Content-Encoding: gzip`` under its own URL: the
same URLs, and about the same bytes, as in production.

The copies are a cache of the found files, kept where JavaScript tools keep theirs
(``node_modules/.cache/sane-static-gz``, ignored by git) and remade when the file changes. Where
that folder cannot be written, the file is served as it is. ``collectstatic`` does not see this
finder (it lists no files); ``find(..., find_all=True)`` (``findstatic``) is left to the others.
"""

from __future__ import annotations

import gzip
import os
import tempfile
from pathlib import Path

from django.conf import settings
from django.contrib.staticfiles.finders import BaseFinder, get_finder

COMPRESSED = (".js", ".mjs", ".css", ".json", ".svg", ".map", ".txt", ".html")
MIN_BYTES = 1024  # smaller files gain nothing worth the extra step


def cache_dir() -> Path:
    return Path(settings.NODE_MODULES) / ".cache" / "sane-static-gz"


class GzipFinder(BaseFinder):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        own = f"{type(self).__module__}.{type(self).__qualname__}"
        self.sources = [get_finder(path) for path in settings.STATICFILES_FINDERS if path != own]

    def check(self, **kwargs):
        return []

    def list(self, ignore_patterns):
        return []  # collectstatic copies the originals; the production storage compresses them

    def find(self, path, find_all=False, **kwargs):
        if find_all or kwargs.get("all") or not path.lower().endswith(COMPRESSED):
            return []
        for finder in self.sources:
            found = finder.find(path)
            if found:
                return self._compressed(path, Path(found)) or []
        return []

    def _compressed(self, path: str, source: Path) -> str | None:
        try:
            stat = source.stat()
            if stat.st_size < MIN_BYTES:
                return None
            target = cache_dir() / (path + ".gz")
            if target.exists() and target.stat().st_mtime == stat.st_mtime:
                return str(target)
            target.parent.mkdir(parents=True, exist_ok=True)
            data = gzip.compress(source.read_bytes(), compresslevel=9, mtime=0)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp-")
            with os.fdopen(fd, "wb") as out:
                out.write(data)
            os.chmod(tmp, 0o644)
            os.utime(tmp, (stat.st_mtime, stat.st_mtime))  # the copy is as new as its source
            os.replace(tmp, target)  # whole or not at all, also with two servers at it
            return str(target)
        except OSError:
            return None
