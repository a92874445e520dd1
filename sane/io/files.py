"""Small file helpers: atomic writes (nothing half-written) and text reading that names the file."""

from __future__ import annotations

import os

from sane.errors import InputError


def atomic_write(path, payload: bytes | str) -> None:
    """Write to a temporary file beside ``path``, then rename it over ``path``."""
    path = os.fspath(path)
    data = payload.encode("utf-8") if isinstance(payload, str) else payload
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise InputError(f"cannot write: {exc.strerror or exc}", path) from None


def text_lines(path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of the non-blank lines of a text file."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not a text file (invalid UTF-8)", path) from None
    if "\x00" in text:
        raise InputError("not a text file (holds NUL bytes)", path)
    return [(i + 1, s.strip()) for i, s in enumerate(text.splitlines()) if s.strip()]
