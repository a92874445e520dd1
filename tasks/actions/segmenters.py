"""The segmenters a project's precompute and one-click use: the geometric one, or its active model.

A project without an active model (tasks.models.learning) gets exactly what the platform always
used: the geometric segmenter for one-click, the settings' proposal scorer and the same version
string, so nothing recomputes. With an active model its file is cached on this machine by version
(``<SANE_VAR_DIR>/models/<version>.pt``, fetched from the default storage, S3 included, when
missing); one-click uses the model's ``oneclick_segmenter`` (geometric, learned or hybrid, chosen by
its held-back scores) and the model scores the proposals. The version names the model and that
choice, so a promotion is a new precompute version.

``project_version`` never loads a model (a web process that only keys a precompute never imports
torch); ``project_segmenters`` builds them, once per process and version.
"""

from __future__ import annotations

import hashlib
import os
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from django.conf import settings
from django.core.files.storage import default_storage

from sane import proposals
from sane.errors import InputError, ModelError
from sane.segmentation import get_segmenter, hybrid
from tasks.models import Project, SegmenterModel

ONECLICK_CHOICES = ("geometric", "learned", "hybrid")
VERSION_HASH_CHARS = 16  # of the model's sha256 in the precompute version (the field holds 100 characters)
_download_lock = threading.Lock()


@dataclass(frozen=True)
class ProjectSegmenters:
    """What precompute runs on a frame of the project: ``oneclick`` segments it (one-click and the
    proposals are fitted on that segmentation), ``scorer`` scores the proposals (None: the geometric
    confidence), ``version`` keys the precompute."""

    oneclick: object
    scorer: object | None
    version: str
    model: SegmenterModel | None = None


def settings_scorer_name() -> str:
    """The settings' proposal scorer (SANE_PROPOSAL_SCORER, else the engine's): the no-model default."""
    return getattr(settings, "SANE_PROPOSAL_SCORER", "") or proposals.DEFAULT_SCORER


def active_model(project: Project | None) -> SegmenterModel | None:
    if project is None:
        return None
    return SegmenterModel.objects.filter(project=project, active=True).first()


def default_version() -> str:
    """Today's version: geometric one-click, proposals scored by the settings' scorer."""
    return proposals.proposer_version(settings_scorer_name())


def model_version_name(model: SegmenterModel) -> str:
    """The precompute version of a model: the proposer, then the model and what one-click uses."""
    base = proposals.proposer_version(proposals.NO_SCORER)
    oneclick = model.oneclick_segmenter
    if oneclick == "hybrid":  # its own code version too (the module imports no torch)
        oneclick += hybrid.HYBRID_VERSION
    return f"{base}+model-{model.loss}-{model.version[:VERSION_HASH_CHARS]}-{oneclick}"


def project_version(project: Project | None) -> str:
    """The precompute version of the project's scenes now (no model is loaded to tell it)."""
    model = active_model(project)
    return default_version() if model is None else model_version_name(model)


def model_cache_dir() -> Path:
    return Path(settings.VAR_DIR) / "models"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def local_model_path(model: SegmenterModel) -> Path:
    """The model's file on this machine, fetched from the default storage when missing; its bytes
    must hash to the model's version (a truncated or foreign file raises ModelError)."""
    path = model_cache_dir() / f"{model.version}.pt"
    if path.is_file():
        return path
    if not model.file:
        raise ModelError(f"segmenter model {model} has no file in the storage")
    with _download_lock:
        if path.is_file():  # another thread fetched it meanwhile
            return path
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.part{os.getpid()}-{threading.get_ident()}")
        try:
            with default_storage.open(model.file.name, "rb") as src, open(tmp, "wb") as dst:
                for block in iter(lambda: src.read(1 << 20), b""):
                    dst.write(block)
            got = _sha256(tmp)
            if got != model.version:
                raise ModelError(f"segmenter model file {model.file.name} hashes to {got[:12]}, "
                                 f"not its version {model.version[:12]}")
            os.replace(tmp, path)
        except OSError as exc:
            raise ModelError(f"cannot fetch segmenter model file {model.file.name}: {exc}") from exc
        finally:
            tmp.unlink(missing_ok=True)
    return path


@lru_cache(maxsize=4)
def _built(path: str, loss: str, oneclick: str):
    """(one-click segmenter, scorer) of one model file, built once per process (torch loads here)."""
    learned = get_segmenter(loss, model=path)
    if oneclick == "geometric":
        return get_segmenter(proposals.default_segmenter_name()), learned
    if oneclick == "learned":
        return learned, learned
    if oneclick == "hybrid":
        return get_segmenter("hybrid", model=path, loss=loss), learned
    raise InputError(f"unknown one-click segmenter {oneclick!r}; known: {list(ONECLICK_CHOICES)}")


def model_segmenters(model: SegmenterModel) -> ProjectSegmenters:
    oneclick, scorer = _built(str(local_model_path(model)), model.loss, model.oneclick_segmenter)
    return ProjectSegmenters(oneclick, scorer, model_version_name(model), model)


def default_segmenters() -> ProjectSegmenters:
    """Today's: a fresh geometric segmenter, the settings' scorer (built once per process)."""
    return ProjectSegmenters(get_segmenter(proposals.default_segmenter_name()),
                             proposals.get_scorer(settings_scorer_name()), default_version())


def project_segmenters(project: Project | None) -> ProjectSegmenters:
    """The segmenters precompute and one-click use for the project's scenes now."""
    model = active_model(project)
    return default_segmenters() if model is None else model_segmenters(model)


def segmenters_for_version(project: Project, version: str) -> ProjectSegmenters:
    """The segmenters that made (or make) ``version`` for the project: the current ones, today's
    default, or one of the project's models. A job queued before a promotion so still computes what
    its version names, never the new model under the old name."""
    model = active_model(project)
    if (model_version_name(model) if model else default_version()) == version:
        return project_segmenters(project)
    if version == default_version():
        return default_segmenters()
    for other in SegmenterModel.objects.filter(project=project).exclude(pk=getattr(model, "pk", None)):
        if model_version_name(other) == version:
            return model_segmenters(other)
    raise InputError(f"precompute version {version!r} names no segmenter of project {project}; "
                     f"its current version is {project_version(project)!r}")


def uses_learned_scores(project: Project | None) -> bool:
    """Whether the project's proposals are scored by a learned segmenter (so low scores are hidden)."""
    return active_model(project) is not None or settings_scorer_name() != proposals.NO_SCORER


def clear_cache() -> None:
    """Forget the built segmenters (tests; a process that replaced model files)."""
    _built.cache_clear()
