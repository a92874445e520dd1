"""Where a training run keeps its files, through Django's storage (local folder or S3 alike).

Checkpoints: ``training/run-<id>/seed-<seed>-<step>.ckpt``. Each is written under a new name and
recorded on the run before the one it replaces is deleted, so a kill at any moment leaves the run
pointing at a whole checkpoint (storage offers no atomic overwrite). A finished run's folder is
emptied; its ``checkpoint`` and ``checkpoint_step`` fields stay as the record of how far it got.
Model files: ``models/<version>.pt`` (the version is the file's sha256, so a name never changes content).
"""

from __future__ import annotations

from pathlib import Path

from django.core.files.storage import default_storage
from django.utils import timezone

from tasks.actions.frames import delete_folder, save_file
from tasks.models import SegmenterModel, TrainingRun


def run_folder(run_id: int) -> str:
    return f"training/run-{int(run_id)}"


def _seed_prefix(run_id: int, seed: int) -> str:
    return f"{run_folder(run_id)}/seed-{int(seed)}-"


def save_checkpoint(run_id: int, seed: int, blob: bytes, step: int) -> str:
    """Store a checkpoint, point the run at it, then delete the one it replaces; returns its name."""
    name = save_file(f"{_seed_prefix(run_id, seed)}{int(step):06d}.ckpt", blob)
    previous = TrainingRun.objects.filter(pk=run_id).values_list("checkpoint", flat=True).first()
    TrainingRun.objects.filter(pk=run_id).update(checkpoint=name, checkpoint_step=int(step),
                                                 heartbeat_at=timezone.now())
    if previous and previous != name and previous.startswith(run_folder(run_id) + "/"):
        default_storage.delete(previous)
    return name


def load_checkpoint(run: TrainingRun, seed: int) -> bytes | None:
    """The run's last checkpoint when it belongs to ``seed`` and is still stored, else None."""
    name = run.checkpoint or ""
    if not name.startswith(_seed_prefix(run.pk, seed)) or not default_storage.exists(name):
        return None
    with default_storage.open(name, "rb") as fh:
        return fh.read()


def clear_checkpoints(run_id: int) -> int:
    """Delete every file in the run's folder (a finished run needs none); returns how many."""
    return delete_folder(run_folder(run_id))


def store_model_file(version: str, blob: bytes) -> str:
    """The model file in storage under its version (stored once); returns its storage name."""
    name = f"models/{version}.pt"
    if default_storage.exists(name):
        return name
    return save_file(name, blob)


def local_model_file(model: SegmenterModel, folder: Path) -> Path:
    """A local copy of a registered model's file (the engine reads paths; storage may be S3)."""
    path = Path(folder) / f"{model.version}.pt"
    if not path.exists():
        with model.file.open("rb") as fh:
            path.write_bytes(fh.read())
    return path
