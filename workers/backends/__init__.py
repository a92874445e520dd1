"""Pluggable crowd backends: ``get_backend("builtin")`` or ``get_backend("mturk", sandbox=True)``."""

from __future__ import annotations

from workers import conf
from workers.backends.base import CrowdBackend
from workers.backends.builtin import BuiltinBackend
from workers.errors import CrowdConfigError

NAMES = ("builtin", "mturk")


def get_backend(name: str, sandbox: bool | None = None) -> CrowdBackend:
    if name == "builtin":
        return BuiltinBackend()
    if name == "mturk":
        from workers.backends import mturk  # loads boto3: only when MTurk is used

        sandbox = conf.mturk_sandbox() if sandbox is None else sandbox
        return mturk.MTurkBackend(mturk.make_client(sandbox), sandbox=sandbox)
    raise CrowdConfigError(f"unknown crowd backend {name!r} (choose from {', '.join(NAMES)})")
