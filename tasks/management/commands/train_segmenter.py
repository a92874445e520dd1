"""python manage.py train_segmenter --project NAME [--steps N] [--seeds 0,1] [--here]: train a project's
segmenter on its accepted labels, judge it on the held-back frames, promote it when it wins."""

from __future__ import annotations

import json

from celery import current_app
from django.core.management.base import BaseCommand, CommandError

from sane.errors import InputError
from tasks.actions.training import runs
from tasks.models import Project, TrainingRun


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise CommandError(f"--seeds takes integers separated by commas, not {text!r}") from None


class Command(BaseCommand):
    help = ("Train a project's segmenter on its accepted labels (one model per seed), judge the models on its "
            "held-back frames and promote the best when it beats the current one by more than the seeds' spread. "
            "Prints the run's result as JSON. With a broker the job is queued for a worker (unless --here); "
            "with none it runs here.")

    def add_arguments(self, parser):
        parser.add_argument("--project", help="the project's name")
        parser.add_argument("--run", type=int, help="resume this queued or running run (a lost worker's) instead")
        parser.add_argument("--steps", type=int)
        parser.add_argument("--seeds", type=_seeds, help="seeds, comma separated (default SANE_TRAINING_SEEDS)")
        parser.add_argument("--loss", choices=("ce", "denoise"))
        parser.add_argument("--synthetic", type=int, help="synthetic frames added to the training frames")
        parser.add_argument("--shared-data", nargs="+", metavar="DIR",
                            help="labelled dataset folders (under SANE_TRAINING_DATA_ROOT) to train on as well")
        parser.add_argument("--device", choices=("cpu", "cuda", "auto"))
        parser.add_argument("--checkpoint-every", type=int, metavar="N")
        parser.add_argument("--train-settings", type=json.loads, default={}, metavar="JSON",
                            help='any other training setting, e.g. \'{"widths": [8, 16, 16, 16], "batch": 2}\'')
        parser.add_argument("--here", action="store_true", help="train in this process even with a broker")

    def handle(self, *args, project, run, train_settings, here, **options):
        if run is not None:
            return self._resume(run, here)
        if not project:
            raise CommandError("give --project NAME (or --run ID to resume a run)")
        try:
            row = Project.objects.get(name=project)
        except Project.DoesNotExist:
            raise CommandError(f"no project named {project!r}") from None
        if not isinstance(train_settings, dict):
            raise CommandError("--train-settings must be a JSON object")
        named = {"steps": options["steps"], "seeds": options["seeds"], "loss": options["loss"],
                 "synthetic": options["synthetic"], "shared_data": options["shared_data"],
                 "device": options["device"], "checkpoint_every": options["checkpoint_every"]}
        wanted = {**train_settings, **{k: v for k, v in named.items() if v is not None}}
        in_process = here or bool(current_app.conf.task_always_eager)
        try:
            started = runs.start_training(row, wanted, queue=not in_process)
        except InputError as exc:
            raise CommandError(f"cannot train: {exc}") from None
        self.stderr.write(f"training run {started.pk} of {row.name}: "
                          + ("training here" if in_process else "queued for a worker"))
        result = runs.run_training(started.pk) if in_process else runs.result_of(started)
        self._print(result)

    def _resume(self, run_id: int, here: bool):
        run = TrainingRun.objects.filter(pk=run_id).first()
        if run is None:
            raise CommandError(f"no training run with id {run_id}")
        if here or current_app.conf.task_always_eager or run.status not in TrainingRun.ACTIVE:
            self._print(runs.run_training(run.pk))
            return
        runs.queue_training(run.pk)
        self.stderr.write(f"training run {run.pk} queued for a worker")
        self._print(runs.result_of(run))

    def _print(self, result: dict):
        self.stdout.write(json.dumps(result, sort_keys=True, default=str))
        if result.get("status") == TrainingRun.Status.FAILED:
            raise CommandError(f"training run {result.get('run')} failed: {result.get('message')}")
