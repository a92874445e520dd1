"""An engine parameter dataclass as the people who override it see it: every key with its type,
default, unit and meaning, and a check of their overrides.

Read from the class itself (its fields, and the docstring written under each field), so a new
parameter is listed, and checked, the moment it is added; no copy is kept by hand. The unit is the
one the docstring names: a first parenthesis such as ``(m)``, ``(m/s^2, world frame)``, a leading
"Metres ..." or a name ending in ``_deg``; a parameter with none is a count, a share, a factor or a
switch.
"""

from __future__ import annotations

import ast
import difflib
import inspect
import json
import math
import re
import textwrap
from dataclasses import MISSING, dataclass, fields

from sane.errors import InputError

_UNIT = r"(?:m|rad|deg|s|px|Hz)(?:\^2)?(?:/(?:s\^2|s|sqrt\(s\)|m))?"
_PAREN_UNIT = re.compile(rf"\(({_UNIT})\s*[,;)]")
_LEADING = {"Metres": "m", "Pixels": "px", "Seconds": "s"}


@dataclass(frozen=True)
class Param:
    name: str
    kind: str  # what to type: number, integer, true/false, text, list of numbers, object
    default: object
    unit: str  # "" for counts, shares, factors and switches
    doc: str  # the field's docstring on one line ("" when it has none)
    section: str  # the ``# --- section ---`` comment above it ("" before the first)

    @property
    def default_json(self) -> str:
        """The default as it is typed in the JSON (``inf``, which JSON has not, as it is)."""
        value = list(self.default) if isinstance(self.default, tuple) else self.default
        if isinstance(value, float) and not math.isfinite(value):
            return str(value)
        return json.dumps(value)


def _kind(default) -> str:
    if isinstance(default, bool):
        return "true/false"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "number"
    if isinstance(default, str):
        return "text"
    if isinstance(default, dict):
        return "object"
    return "list of numbers"


def unit_of(name: str, doc: str) -> str:
    """The unit a parameter's docstring names ("" when it names none)."""
    m = _PAREN_UNIT.search(doc)
    if m:
        return m.group(1)
    first = doc.split(" ", 1)[0].rstrip(":,")
    if first in _LEADING:
        return _LEADING[first]
    if name.endswith("_deg"):
        return "deg"
    return ""


def _docs_and_sections(cls) -> tuple[dict[str, str], dict[str, str]]:
    """{field: its docstring} and {field: its section} from the class's source."""
    source = textwrap.dedent(inspect.getsource(cls))
    body = ast.parse(source).body[0].body
    lines = source.splitlines()
    docs, sections, section, line = {}, {}, "", 0
    for stmt, after in zip(body, body[1:] + [None]):
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        for text in lines[line:stmt.lineno - 1]:  # comments between the previous field and this one
            m = re.match(r"\s*#\s*-+\s*(.*?)\s*-*\s*$", text)
            if m and m.group(1):
                section = m.group(1)
        line = stmt.lineno
        sections[stmt.target.id] = section
        if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
            docs[stmt.target.id] = " ".join(after.value.value.split())
    return docs, sections


def describe(cls) -> list[Param]:
    """Every field of the parameter dataclass ``cls``, in the order of the class."""
    docs, sections = _docs_and_sections(cls)
    defaults = cls()
    out = []
    for f in fields(cls):
        if f.default is MISSING and f.default_factory is MISSING:
            continue
        default = getattr(defaults, f.name)
        doc = docs.get(f.name, "")
        out.append(Param(f.name, _kind(default), default, unit_of(f.name, doc), doc, sections.get(f.name, "")))
    return out


def conventions(cls) -> str:
    """The class docstring's lines after its first (e.g. "Lengths are metres, angles radians ...")."""
    doc = inspect.getdoc(cls) or ""
    rest = doc.split("\n\n", 1)[1] if "\n\n" in doc else ""
    return " ".join(rest.split())


def _fits(default, value) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, (int, float)):
        return (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                and (isinstance(default, float) or isinstance(value, int)))
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, dict):
        return isinstance(value, dict)
    return isinstance(value, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)


def check_overrides(cls, data, label: str):
    """``cls`` with the overrides ``data`` (a mapping of key to value) applied, or InputError naming
    the key and what it must be: an unknown key (with the nearest known one), a value of the wrong
    type, or one the class itself refuses."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError(f"{label} overrides must be a JSON object of key: value, not {type(data).__name__}")
    params = {p.name: p for p in describe(cls)}
    for name in sorted(set(data) - set(params)):
        near = difflib.get_close_matches(name, params, n=1)
        raise InputError(f"{label}: unknown key {name!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
                         + "; the keys are listed under the field")
    for name, value in data.items():
        p = params[name]
        if not _fits(p.default, value):
            unit = f" in {p.unit}" if p.unit else ""
            raise InputError(f"{label}: {name} must be {p.kind}{unit} like its default {p.default_json}, "
                             f"got {json.dumps(value)}")
    try:
        return cls(**data)
    except InputError as exc:
        raise InputError(f"{label}: {exc.reason}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label}: {exc}") from None
