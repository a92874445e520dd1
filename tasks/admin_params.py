"""The project form's engine overrides (one-click, tracking) documented where they are typed.

The help under each JSON field is the engine's own list (``sane.paramdoc``: every key with its type,
default, unit and meaning, read from the dataclass), so it cannot fall behind the engine; a bad key
or value is refused at save by ``Project.clean``.
"""

from __future__ import annotations

from django.template.loader import render_to_string

from sane.paramdoc import conventions, describe
from tasks.models import Project

EXAMPLES = {"oneclick_params": '{"radius": 0.5, "use_size_priors": false}',
            "tracking_params": '{"padding": 1.5, "refine": false}'}


def override_help(field_name: str) -> str:
    """HTML: how to type the overrides, then every key (folded) with type, default, unit, meaning."""
    cls, label = Project.overridden(field_name)
    return render_to_string("admin/tasks/project/override_help.html", {
        "field_name": field_name, "label": label, "path": f"{cls.__module__.rsplit('.', 1)[0]}.{cls.__name__}",
        "example": EXAMPLES[field_name], "params": describe(cls), "conventions": conventions(cls)})
