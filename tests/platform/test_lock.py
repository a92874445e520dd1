"""The lock (constraints.txt): every dependency of pyproject.toml pinned to one exact version, that
version allowed by pyproject, used by every install (make setup, .ci/run, the Dockerfile), and the
environment the tests run in is the locked one."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.conftest import ROOT

LOCK = ROOT / "constraints.txt"


def locked() -> dict[str, Version]:
    out = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        assert m, f"constraints.txt: {line!r} is not NAME==VERSION"
        name = canonicalize_name(m.group(1))
        assert name not in out, f"constraints.txt pins {name} twice"
        out[name] = Version(m.group(2))
    return out


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    return [Requirement(r) for r in reqs]


def test_every_dependency_is_pinned_to_a_version_pyproject_allows():
    pins = locked()
    for req in declared():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is in pyproject.toml but not in constraints.txt (run make lock)"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {name}=={pins[name]}, which pyproject.toml's {req} refuses (run make lock)")


def test_the_lock_has_no_local_version_labels():
    """torch's +cpu would tie the lock to one wheel index."""
    assert not [v for v in locked().values() if v.local], "drop local labels (make lock does)"


@pytest.mark.parametrize("path", ["Makefile", ".ci/run", "Dockerfile"])
def test_every_install_uses_the_lock(path):
    text = (ROOT / path).read_text()
    installs = [line for line in text.splitlines() if re.search(r"pip install\b", line)
                and not re.search(r"^\s*#", line) and "$$tmp" not in line]
    if path == ".ci/run":  # CI installs through make setup
        assert "make test" in text and "make check" in text
        return
    assert installs, f"{path} installs nothing?"
    for line in installs:
        assert re.search(r"-c \S*(constraints\.txt|\$\(LOCK\))", line), f"{path}: an install without the lock: {line}"


def test_the_environment_is_the_locked_one():
    """What the tests run with is what the lock says (a stale .venv after `make lock` fails here)."""
    pins, wrong = locked(), []
    for dist in metadata.distributions():
        name = canonicalize_name(dist.metadata["Name"])
        if name in pins and Version(Version(dist.version).base_version) != Version(pins[name].base_version):
            wrong.append(f"{name} {dist.version} (locked {pins[name]})")
    assert not wrong, "installed versions differ from constraints.txt: " + ", ".join(sorted(wrong))
