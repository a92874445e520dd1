"""Load a script of ``scripts/`` (not a package) as a module for its tests, leaving no trace."""

from __future__ import annotations

import importlib.util
import sys

from tests.conftest import ROOT


def load_script(name: str):
    """``scripts/<name>.py`` as a module: no ``scripts/__pycache__`` in the checkout, and ``sys.path``
    as it was (the scripts put ``scripts/`` on it to import their siblings)."""
    path = ROOT / "scripts" / f"{name}.py"
    saved, no_cache = list(sys.path), sys.dont_write_bytecode
    sys.dont_write_bytecode = True
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = saved
        sys.dont_write_bytecode = no_cache
    return module
