"""python manage.py measure_sensors [--scene ID ...] [--missing]: measure scenes' sensor profiles again."""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from sane.errors import InputError
from tasks.actions.sensor import measure_scene, scene_sensor
from tasks.models import Scene


class Command(BaseCommand):
    help = ("Measure the sensor profile (beams, field of view, mounting height, range, intensity) of scenes "
            "from their stored frames and keep it on each scene: for scenes imported before profiles existed, "
            "or measured by an older engine.")

    def add_arguments(self, parser):
        parser.add_argument("--scene", type=int, action="append", help="scene id (repeatable; default: all)")
        parser.add_argument("--missing", action="store_true",
                            help="only scenes with no profile the assists can use (none yet, or an older version)")

    def handle(self, *args, scene, missing, **options):
        scenes = Scene.objects.order_by("pk")
        if scene:
            scenes = scenes.filter(pk__in=scene)
            absent = set(scene) - set(scenes.values_list("pk", flat=True))
            if absent:
                raise CommandError(f"no scene with id {sorted(absent)}")
        failed = []
        for row in scenes:
            if missing and scene_sensor(row) is not None:
                continue
            try:
                profile = measure_scene(row)
            except (InputError, OSError) as exc:
                failed.append(row.pk)
                self.stderr.write(f"scene {row.pk} ({row.name}): not measured: {exc}")
            else:
                self.stdout.write(f"scene {row.pk} ({row.name}): {profile.summary()}")
        if failed:
            raise CommandError(f"{len(failed)} scene(s) not measured: {failed}")
