"""The project's model registry: which segmenter model is active, and a manager's pin and roll back.

Each change runs in one transaction with the project row locked, so two changes of one project
never interleave (the database's one-active-model constraint backs it). Every change is recorded
on the models it touches, in ``model.data["history"]``: a list of {"at", "action", "reason",
"previous"} entries, oldest first (``previous``: the id of the model active before, None for the
geometric segmenter). ``roll_back`` walks that record back: rolling back twice from C (activated
over B, itself over A) gives B, then A, then geometric.

When the active model changes, the frames no worker has started on are precomputed again with it
(``tasks.actions.precompute.rerun_unannotated``, after the transaction commits).
"""

from __future__ import annotations

from django.db import transaction
from django.utils import timezone

from tasks.actions import precompute
from tasks.models import Project, SegmenterModel

_UNSET = object()


def active_model(project: Project) -> SegmenterModel | None:
    """The project's active model; None means the geometric segmenter."""
    return SegmenterModel.objects.filter(project=project, active=True).first()


def history(model: SegmenterModel) -> list[dict]:
    return list((model.data or {}).get("history") or [])


def _record(model: SegmenterModel, action: str, reason: str, previous=None) -> None:
    data = dict(model.data or {})
    data["history"] = history(model) + [{"at": timezone.now().isoformat(), "action": action,
                                         "reason": str(reason), "previous": previous}]
    model.data = data


def _lock(project_id: int) -> Project:
    return Project.objects.select_for_update().get(pk=project_id)


def _rerun_after_commit(project: Project) -> None:
    """Precompute again, with the new active model, the frames no worker has started on."""
    transaction.on_commit(lambda: precompute.rerun_unannotated(project))


def _switch(project: Project, model: SegmenterModel | None, reason: str, previous=_UNSET,
            pinned: bool | None = None) -> SegmenterModel | None:
    """Make ``model`` the active one (None: geometric), in the caller's transaction; returns it."""
    current = SegmenterModel.objects.select_for_update().filter(project=project, active=True).first()
    if model is not None and current is not None and current.pk == model.pk:
        if pinned is not None and model.pinned != pinned:
            model.pinned = pinned
            _record(model, "pinned" if pinned else "unpinned", reason, previous=None)
            model.save(update_fields=["pinned", "data"])
        return model
    now = timezone.now()
    if current is not None:
        current.active = current.pinned = False
        _record(current, "deactivated", reason, previous=None if model is None else model.pk)
        current.save(update_fields=["active", "pinned", "data"])
    if model is not None:
        model = SegmenterModel.objects.select_for_update().get(pk=model.pk)
        model.active, model.activated_at = True, now
        model.pinned = bool(pinned)
        _record(model, "activated", reason, previous=(None if current is None else current.pk)
                if previous is _UNSET else previous)
        if pinned:
            _record(model, "pinned", reason)
        model.save(update_fields=["active", "activated_at", "pinned", "data"])
    _rerun_after_commit(project)
    return model


def activate(model: SegmenterModel, reason: str) -> SegmenterModel:
    """Make ``model`` its project's active model (the one active before is recorded, to roll back to)."""
    with transaction.atomic():
        project = _lock(model.project_id)
        return _switch(project, model, reason)


def pin(model: SegmenterModel, reason: str = "pinned by a manager") -> SegmenterModel:
    """Activate ``model`` and keep it active whatever later runs score (another model's pin is dropped)."""
    with transaction.atomic():
        project = _lock(model.project_id)
        return _switch(project, model, reason, pinned=True)


def unpin(model: SegmenterModel, reason: str = "unpinned by a manager") -> SegmenterModel:
    """Let later runs replace ``model`` again; it stays active until one does."""
    with transaction.atomic():
        _lock(model.project_id)
        model = SegmenterModel.objects.select_for_update().get(pk=model.pk)
        if model.pinned:
            model.pinned = False
            _record(model, "unpinned", reason)
            model.save(update_fields=["pinned", "data"])
        return model


def _activated_over(model: SegmenterModel):
    """The model active before ``model`` was last activated (an id, or None for geometric)."""
    for entry in reversed(history(model)):
        if entry.get("action") == "activated":
            return entry.get("previous")
    return None


def roll_back(project: Project, reason: str = "rolled back by a manager") -> SegmenterModel | None:
    """Re-activate the model that was active before the current one (None: back to geometric).

    A pinned current model is unpinned by it: rolling back is the manager's own decision."""
    with transaction.atomic():
        project = _lock(project.pk)
        current = SegmenterModel.objects.filter(project=project, active=True).first()
        if current is None:
            return None
        target_id = _activated_over(current)
        target = SegmenterModel.objects.filter(project=project, pk=target_id).first() if target_id else None
        text = f"{reason} (from {current.loss}-{current.version[:12]})"
        if target is None:
            return _switch(project, None, text)
        # the target takes back its own place in the record, so a second roll back goes further back
        return _switch(project, target, text, previous=_activated_over(target))
