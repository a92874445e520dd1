"""python manage.py precompute --scene ID [--wait]: segmentation, proposals and tracks of a scene."""

from __future__ import annotations

import time

from django.core.management.base import BaseCommand, CommandError

from tasks.actions import precompute
from tasks.jobs import detach_precompute, runs_in_process, start_precompute
from tasks.models import Proposal, Scene


class Command(BaseCommand):
    help = ("Queue the precompute jobs of scenes and return (with no broker: run them in a detached "
            "process); --wait waits until they are done (with no broker: runs them here).")

    def add_arguments(self, parser):
        parser.add_argument("--scene", type=int, action="append", required=True, help="scene id (repeatable)")
        parser.add_argument("--wait", action="store_true", help="wait until the scenes are ready")
        parser.add_argument("--timeout", type=float, default=3600.0)

    def handle(self, *args, scene, wait, timeout, **options):
        scenes = list(Scene.objects.filter(pk__in=scene))
        missing = set(scene) - {s.pk for s in scenes}
        if missing:
            raise CommandError(f"no scene with id {sorted(missing)}")
        ids = sorted(s.pk for s in scenes)
        if not wait and runs_in_process():
            detach_precompute(ids)
            self.stdout.write(f"precompute of scene(s) {ids} runs in the background; status and progress "
                              "show in the admin's scene list")
            return
        started = time.perf_counter()
        results = {}
        for s in scenes:
            try:
                results[s.pk] = start_precompute(s)
            except Exception as exc:  # noqa: BLE001 - no broker: the job ran here and failed
                precompute.mark_scene(s.pk, Scene.Status.FAILED, f"{exc.__class__.__name__}: {exc}")
                raise CommandError(f"scene {s.pk} failed: {exc}") from None
        self.stdout.write(f"queued precompute of scene(s) {sorted(results)}")
        if not wait:
            return
        for pk, result in results.items():
            try:
                result.get(timeout=timeout, propagate=True)
            except Exception as exc:  # noqa: BLE001 - the job's own error is shown, not a traceback
                raise CommandError(f"scene {pk} failed: {exc}") from None
            row = Scene.objects.get(pk=pk)
            proposals = Proposal.objects.filter(frame__scene_id=pk).count()
            self.stdout.write(f"scene {pk} {row.status} after {time.perf_counter() - started:.1f} s: "
                              f"{proposals} proposals")
