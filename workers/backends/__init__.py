"""Pluggable crowd backends: ``get_backend("builtin")`` or ``get_backend("mturk", sandbox=True)``."""

from __future__ import annotations

from workers.backends.base import CrowdBackend
from workers.errors import CrowdConfigError

NAMES = ("builtin", "mturk")


def get_backend(name: str, sandbox: bool | None = None) -> CrowdBackend:
    if name == "builtin":
        from workers.backends.builtin import BuiltinBackend

        return BuiltinBackend()
    if name == "mturk":
        from workers import conf
        from workers.backends import mturk

        sandbox = conf.mturk_sandbox() if sandbox is None else sandbox
        return mturk.MTurkBackend(mturk.make_client(sandbox), sandbox=sandbox)
    raise CrowdConfigError(f"unknown crowd backend {name!r} (choose from {', '.join(NAMES)})")
