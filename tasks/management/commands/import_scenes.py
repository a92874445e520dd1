"""python manage.py import_scenes --project NAME PATH... [--labels reference|proposals|ignore] [--synthetic N]"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError
from tqdm import tqdm

from sane.errors import InputError
from sane.synthetic import SyntheticConfig, make_scene
from tasks.actions.importing import LABEL_MODES, import_scenes, load_for_import
from tasks.models import Project


class Command(BaseCommand):
    help = ("Import scenes from data folders the engine reads (KITTI object / tracking / raw, JSON scene, a "
            "folder of point files: .las/.laz, .pcd, .bin, .npy) "
            "or synthetic ones. Re-importing the same data is a no-op; a broken scene is stored not at all. "
            "Frames over SANE_MAX_POINTS_PER_FRAME points or SANE_MAX_POINT_FILE_BYTES bytes are refused, "
            "and so is a JSON scene naming a file outside its folder.")

    def add_arguments(self, parser):
        parser.add_argument("paths", nargs="*", help="data folders or JSON scene files")
        parser.add_argument("--project", required=True, help="project name (created when missing)")
        parser.add_argument("--labels", choices=LABEL_MODES, default="reference",
                            help="what the source's boxes become (default: reference labels)")
        parser.add_argument("--synthetic", type=int, default=0, metavar="N", help="also import N synthetic scenes")
        parser.add_argument("--synthetic-frames", type=int, default=10)
        parser.add_argument("--seed", type=int, default=0, help="first seed of the synthetic scenes")

    def handle(self, *args, paths, project, labels, synthetic, synthetic_frames, seed, **options):
        if not paths and not synthetic:
            raise CommandError("give at least one PATH or --synthetic N")
        scenes = []
        for path in paths:
            try:
                scenes.extend(load_for_import(path))
            except InputError as exc:
                raise CommandError(f"cannot read {path}: {exc}") from None
        if synthetic:
            scenes.extend(make_scene(SyntheticConfig(seed=seed + i, n_frames=synthetic_frames))
                          for i in range(synthetic))
        project_row, _ = Project.objects.get_or_create(name=project)
        total = sum(len(s.frames) for s in scenes)
        with tqdm(total=total, unit="frame", desc="importing", disable=options.get("verbosity", 1) == 0) as bar:
            results = import_scenes(project_row, scenes, labels, progress=bar.update)
        failed = []
        for r in results:
            if r.error:
                failed.append(f"{r.name}: {r.error}")
                self.stderr.write(f"FAILED {r.name}: {r.error}")
            elif r.created:
                self.stdout.write(f"imported scene {r.scene.pk} {r.name!r}: {r.scene.frame_count} frames")
            elif r.images_added:
                self.stdout.write(f"already imported: scene {r.scene.pk} {r.name!r}: {r.images_added} camera "
                                  "image(s) added")
            else:
                self.stdout.write(f"already imported: scene {r.scene.pk} {r.name!r} (no change)")
        if failed:
            raise CommandError(f"{len(failed)} of {len(results)} scene(s) failed to import (nothing of them "
                               "was stored): " + "; ".join(failed))
