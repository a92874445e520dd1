"""Pluggable crowd backends: ``get_backend("builtin")``, ``get_backend("mturk", sandbox=True)``,
``get_backend("prolific", policy=...)`` (the policy carries Prolific's service fee rate)."""

from __future__ import annotations

from workers import conf
from workers.backends.base import CrowdBackend
from workers.backends.builtin import BuiltinBackend
from workers.errors import CrowdConfigError

NAMES = ("builtin", "mturk", "prolific")


def get_backend(name: str, sandbox: bool | None = None, policy=None) -> CrowdBackend:
    if name == "builtin":
        return BuiltinBackend()
    if name == "mturk":
        from workers.backends import mturk  # loads boto3: only when MTurk is used

        sandbox = conf.mturk_sandbox() if sandbox is None else sandbox
        return mturk.MTurkBackend(mturk.make_client(sandbox), sandbox=sandbox)
    if name == "prolific":
        from workers.backends.prolific import ProlificBackend  # loads requests: only when Prolific is used

        return ProlificBackend(fee_rate=getattr(policy, "prolific_fee_rate", None))
    raise CrowdConfigError(f"unknown crowd backend {name!r} (choose from {', '.join(NAMES)})")
