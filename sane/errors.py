"""One exception family for everything the engine refuses, so callers catch one thing."""

from __future__ import annotations

import os


class SaneError(Exception):
    """Base of every error the engine raises on purpose."""


class InputError(SaneError, ValueError):
    """Bad input data: names the file (when there is one) and the reason."""

    def __init__(self, reason: str, path: str | os.PathLike | None = None):
        self.reason = reason
        self.path = None if path is None else os.fspath(path)
        super().__init__(f"{self.path}: {reason}" if self.path else reason)


class ModelError(SaneError):
    """A model file that cannot be used (missing, wrong version, corrupt)."""
