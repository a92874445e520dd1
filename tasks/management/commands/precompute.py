"""python manage.py precompute --scene ID [--wait]: segmentation, proposals and tracks of a scene."""

from __future__ import annotations

import time

from django.core.management.base import BaseCommand, CommandError

from tasks.jobs import start_precompute
from tasks.models import Proposal, Scene


class Command(BaseCommand):
    help = "Queue (or, with no broker, run) the precompute jobs of scenes."

    def add_arguments(self, parser):
        parser.add_argument("--scene", type=int, action="append", required=True, help="scene id (repeatable)")
        parser.add_argument("--wait", action="store_true", help="wait until the scenes are ready")
        parser.add_argument("--timeout", type=float, default=3600.0)

    def handle(self, *args, scene, wait, timeout, **options):
        scenes = list(Scene.objects.filter(pk__in=scene))
        missing = set(scene) - {s.pk for s in scenes}
        if missing:
            raise CommandError(f"no scene with id {sorted(missing)}")
        started = time.perf_counter()
        results = {s.pk: start_precompute(s) for s in scenes}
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
