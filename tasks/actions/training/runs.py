"""Training runs of a project's segmenter: starting one, and the job that trains, judges and promotes.

``start_training`` checks the settings and the data, refuses a second run while one is queued or
running (``TrainingBusy``; a database constraint backs it), and queues the job. ``run_training`` is
the job's body, keyed by the run: a finished run answers with its result, and a job that finds the
project's lock held by another process answers "busy" at once. It trains one model per seed
(``sane.segmentation.train.train_model``) with checkpoints in storage, resumes from the last one
after a lost worker, registers each finished seed's model at once (a later kill never retrains it),
then judges them on the held-back frames (``judging``). The frames a run trains and is judged on are
fixed when it first starts (``result["data"]``), so a resumed run sees the data it began with.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from celery import current_app
from django.conf import settings as django_settings
from django.db import IntegrityError, connection, transaction
from django.db.models import F
from django.utils import timezone

from sane.errors import InputError, SaneError
from sane.segmentation.spec import TrainSpec
from tasks.actions.training import files, judging
from tasks.actions.training.data import training_frames
from tasks.actions.training.lock import project_lock
from tasks.models import Project, SegmenterModel, TrainingRun

log = logging.getLogger(__name__)

JOB_NAME = "tasks.train_segmenter"  # tasks.training_jobs.train_segmenter
RUN_KEYS = ("seeds", "shared_data", "checkpoint_every")  # run settings that are not the TrainSpec's
HEARTBEAT_SECONDS = 5.0  # progress is written at most this often (and at every checkpoint)
MAX_SEEDS = 8


class TrainingBusy(InputError):
    """The project already has a training run queued or running."""


def _setting(name: str, default):
    return getattr(django_settings, name, default)


def default_settings() -> dict:
    """The platform's defaults (SANE_TRAINING_* settings) under a run's own settings."""
    return {"steps": int(_setting("SANE_TRAINING_STEPS", 1000)),
            "synthetic": int(_setting("SANE_TRAINING_SYNTHETIC", 100)),
            "device": str(_setting("SANE_TRAINING_DEVICE", "auto")),
            "seeds": list(_setting("SANE_TRAINING_SEEDS", [0, 1])),
            "checkpoint_every": int(_setting("SANE_TRAINING_CHECKPOINT_EVERY", 100))}


def _seeds(value) -> list[int]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list | tuple) or not value:
        raise InputError(f"training setting seeds must be a non-empty list of integers, got {value!r}")
    out = []
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise InputError(f"training setting seeds must hold integers >= 0, got {s!r}")
        if s not in out:
            out.append(s)
    if len(out) > MAX_SEEDS:
        raise InputError(f"training setting seeds: at most {MAX_SEEDS} seeds, got {len(out)}")
    return out


def data_root() -> Path:
    return Path(_setting("SANE_TRAINING_DATA_ROOT", "") or _setting("SANE_DATA_DIR", ".")).resolve()


def _shared_data(value) -> list[str]:
    """Labelled dataset folders to train on as well; each must lie under SANE_TRAINING_DATA_ROOT."""
    if value in (None, ""):
        return []
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list | tuple):
        raise InputError(f"training setting shared_data must be a list of folders, got {value!r}")
    root, out = data_root(), []
    for item in value:
        if not isinstance(item, str) or not item.strip():
            raise InputError(f"training setting shared_data holds {item!r}, not a folder name")
        path = Path(item)
        path = (path if path.is_absolute() else root / path).resolve()
        if not path.is_relative_to(root):
            raise InputError(f"shared data folder {item!r} is not under the training data root {root}")
        if not path.is_dir():
            raise InputError(f"shared data folder {item!r} does not exist under {root}")
        out.append(str(path))
    return out


def clean_settings(raw: dict | None) -> dict:
    """A run's settings, checked and completed: the TrainSpec's fields (``seed`` left to ``seeds``),
    ``seeds``, ``shared_data`` (absolute folders) and ``checkpoint_every``. InputError names a bad one."""
    if raw is not None and not isinstance(raw, dict):
        raise InputError(f"training settings must be a dict, got {type(raw).__name__}")
    raw = dict(raw or {})
    if "seed" in raw:
        if "seeds" in raw:
            raise InputError("give the training setting seeds or seed, not both")
        raw["seeds"] = [raw.pop("seed")]
    merged = {**default_settings(), **raw}
    seeds = _seeds(merged.pop("seeds"))
    shared = _shared_data(merged.pop("shared_data", None))
    every = merged.pop("checkpoint_every")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"training setting checkpoint_every must be a positive number of steps, got {every!r}")
    spec = TrainSpec.from_dict({**merged, "seed": seeds[0]}).to_dict()
    del spec["seed"]
    return {**spec, "seeds": seeds, "shared_data": shared, "checkpoint_every": every}


def spec_for(run_settings: dict, seed: int) -> TrainSpec:
    return TrainSpec.from_dict({k: v for k, v in run_settings.items() if k not in RUN_KEYS} | {"seed": int(seed)})


def active_run(project: Project) -> TrainingRun | None:
    return TrainingRun.objects.filter(project=project, status__in=TrainingRun.ACTIVE).first()


def _busy(project: Project, run: TrainingRun) -> TrainingBusy:
    return TrainingBusy(f"project {project.name!r} already has training run {run.pk} {run.get_status_display()}"
                        f" ({run.message or 'waiting for a worker'}): wait for it to end (a run that a lost "
                        f"worker left behind resumes with `manage.py train_segmenter --run {run.pk}`)")


def start_training(project: Project, settings: dict | None = None, *, queue: bool = True) -> TrainingRun:
    """Create a queued run and queue its job (``queue=False``: the caller runs ``run_training`` itself).

    Refuses with InputError before anything is stored when the settings are bad or the project has
    no data to train and judge on, and with TrainingBusy when it has a run queued or running."""
    clean = clean_settings(settings)
    training_frames(project)  # refuses now, not minutes later in the job, when nothing is accepted or held back
    current = active_run(project)
    if current is not None:
        raise _busy(project, current)
    try:
        with transaction.atomic():
            run = TrainingRun.objects.create(project=project, settings=clean, message="waiting for a worker")
    except IntegrityError:  # another request created one in between: the constraint refused this one
        raise _busy(project, active_run(project) or TrainingRun(project=project)) from None
    if queue:
        queue_training(run.pk)
        run.refresh_from_db()
    return run


def _run_in_thread(run_id: int) -> None:
    try:
        run_training(run_id)
    except Exception:  # noqa: BLE001 - recorded on the run (failed, with the message) by run_training
        log.exception("training run %s failed", run_id)
    finally:
        connection.close()  # this thread's own connection


def queue_training(run_id: int) -> str:
    """Queue the run's job ("tasks.train_segmenter", sent by name: the jobs module imports this one).

    Returns how it runs: "queued" for a worker (after the transaction commits), or with no broker (the
    embedded default) "background" in a thread of this process, or "here", before returning, inside a
    transaction (another connection could not see the new run's row)."""
    if not current_app.conf.task_always_eager:
        transaction.on_commit(lambda: current_app.send_task(JOB_NAME, args=[run_id]))
        return "queued"
    if connection.in_atomic_block:
        run_training(run_id)
        return "here"
    threading.Thread(target=_run_in_thread, args=(run_id,), name=f"sane-training-{run_id}", daemon=True).start()
    return "background"


def shared_frames(folders: list[str]) -> list:
    """Frames with labels and a camera calibration in the shared dataset folders (as the CLI's --data)."""
    from sane.io import load_dataset

    out = []
    for folder in folders:
        for scene in load_dataset(folder):
            out.extend(f for f in scene.frames if f.calib is not None)
    return out


def result_of(run: TrainingRun) -> dict:
    return {"run": run.pk, "status": run.status, "message": run.message, **(run.result or {})}


def _update(run_id: int, **fields) -> None:
    TrainingRun.objects.filter(pk=run_id).update(**fields)


def _save_result(run: TrainingRun, **parts) -> None:
    run.result = {**(run.result or {}), **parts}
    _update(run.pk, result=run.result)


def run_training(run_id: int) -> dict:
    """The training job (see the module docstring); returns the run's result."""
    run = TrainingRun.objects.select_related("project").get(pk=run_id)
    if run.status not in TrainingRun.ACTIVE:
        return result_of(run)
    with project_lock(run.project_id) as held:
        if not held:
            return {"run": run.pk, "status": run.status, "busy": True,
                    "message": f"another process holds project {run.project}'s training lock"}
        run.refresh_from_db()
        if run.status not in TrainingRun.ACTIVE:
            return result_of(run)
        try:
            _train_and_judge(run)
        except SaneError as exc:  # bad data, settings or model file: the run says why
            _update(run.pk, status=TrainingRun.Status.FAILED, message=str(exc)[:1000], finished_at=timezone.now())
        except Exception as exc:
            _update(run.pk, status=TrainingRun.Status.FAILED, message=f"{type(exc).__name__}: {exc}"[:1000],
                    finished_at=timezone.now())
            raise
        run.refresh_from_db()
        return result_of(run)


class _Progress:
    """Writes the run's progress, message and heartbeat, at most every HEARTBEAT_SECONDS."""

    def __init__(self, run_id: int, parts: int):
        self.run_id, self.parts, self.last = run_id, parts, 0.0

    def __call__(self, part: int, share: float, message: str, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self.last >= HEARTBEAT_SECONDS:
            self.last = now
            _update(self.run_id, progress=min(1.0, (part + share) / self.parts), message=message[:1000],
                    heartbeat_at=timezone.now())


def _train_and_judge(run: TrainingRun) -> None:
    project = run.project
    was_running = run.status == TrainingRun.Status.RUNNING  # a worker died with it: this is a resume
    now = timezone.now()
    _update(run.pk, status=TrainingRun.Status.RUNNING, started_at=run.started_at or now, heartbeat_at=now,
            resumed=F("resumed") + int(was_running), message="loading the training frames")
    run.refresh_from_db()
    settings = run.settings
    data = training_frames(project, selection=(run.result or {}).get("data"))
    if "data" not in (run.result or {}):
        _save_result(run, data=data.summary | {"shared_data": settings["shared_data"]})
    frames = data.train + shared_frames(settings["shared_data"])
    seeds = [int(s) for s in settings["seeds"]]
    progress = _Progress(run.pk, len(seeds) + 1)
    models: dict[int, SegmenterModel] = {}
    for i, seed in enumerate(seeds):
        models[seed] = _train_seed(run, i, seed, frames, data, progress)
    progress(len(seeds), 0.0, f"scoring {len(models)} model(s) on {len(data.heldback)} held-back frame(s)",
             force=True)

    def scored(scores: dict) -> None:
        _save_result(run, scores=scores)
        progress(len(seeds), 0.9 * len(scores) / len(models), f"scored {len(scores)} of {len(models)} model(s) "
                 f"on {len(data.heldback)} held-back frame(s)", force=True)

    raw = judging.score_candidates(run, data.heldback, models, (run.result or {}).get("scores"), scored)
    verdict = judging.judge(run, data.heldback, models, raw, float(_setting("SANE_TRAINING_MIN_MARGIN", 0.01)))
    _save_result(run, judged=verdict)
    files.clear_checkpoints(run.pk)
    message = verdict["decision"]["reasons"][-1]
    if verdict["outcome"] == "pinned":
        message = f"pinned model kept active ({verdict['current']['name']}); " + message
    _update(run.pk, status=TrainingRun.Status.DONE, progress=1.0, message=message[:1000], finished_at=timezone.now())


def _train_seed(run: TrainingRun, i: int, seed: int, frames, data, progress) -> SegmenterModel:
    """The seed's registered model: found when an earlier job got that far, else trained (resuming
    from the seed's checkpoint when there is one) and registered."""
    done = ((run.result or {}).get("seeds") or {}).get(str(seed))
    if done and SegmenterModel.objects.filter(pk=done["model"]).exists():
        return SegmenterModel.objects.get(pk=done["model"])
    from sane.segmentation.train import train_model  # torch: only in the job

    spec = spec_for(run.settings, seed)
    resume = files.load_checkpoint(run, seed)
    if resume is not None:
        progress(i, run.checkpoint_step / spec.steps, f"seed {seed}: resuming at step {run.checkpoint_step}",
                 force=True)

    def on_step(step, steps, loss):
        progress(i, step / steps, f"seed {seed} ({i + 1}/{len(run.settings['seeds'])}): step {step}/{steps}, "
                                  f"loss {loss:.4f}")

    def on_checkpoint(blob, step):
        files.save_checkpoint(run.pk, seed, blob, step)

    try:
        trained = train_model(frames, spec, checkpoint=on_checkpoint, resume=resume, progress=on_step,
                              checkpoint_every=int(run.settings["checkpoint_every"]))
    except InputError as exc:
        if resume is None:
            raise
        log.warning("training run %s seed %s: checkpoint refused (%s); training the seed again", run.pk, seed, exc)
        trained = train_model(frames, spec, checkpoint=on_checkpoint, progress=on_step,
                              checkpoint_every=int(run.settings["checkpoint_every"]))
    model = _register(run, seed, spec, trained, data)
    record = {k: v for k, v in trained.record.items() if k != "losses"}
    _save_result(run, seeds={**((run.result or {}).get("seeds") or {}),
                             str(seed): {"model": model.pk, "version": model.version, "record": record}})
    progress(i + 1, 0.0, f"seed {seed}: trained {model.loss}-{model.version[:12]}", force=True)
    return model


def _register(run: TrainingRun, seed: int, spec: TrainSpec, trained, data) -> SegmenterModel:
    """The seed's model in the registry (a candidate), its file in storage under its version."""
    name = files.store_model_file(trained.version, trained.model_bytes)
    info = {"train_frames": data.summary["train_frames"], "train": data.summary["train"],
            "shared_data": run.settings["shared_data"], "heldback_frames": data.summary["heldback_frames"],
            "train_classes": data.summary["train_classes"], "record": {k: v for k, v in trained.record.items()
                                                                       if k != "losses"}}
    model, _ = SegmenterModel.objects.get_or_create(
        project=run.project, version=trained.version,
        defaults={"loss": spec.loss, "file": name, "settings": spec.to_dict(), "data": info, "training_run": run})
    return model
