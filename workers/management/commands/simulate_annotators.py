"""python manage.py simulate_annotators --project NAME --workers N --profile skilled|crowd --seed S
[--server URL] [--target 0.7] [--budget 40] [--min-points 20]

Simulated workers take the project's open built-in assignments through the start links and the
annotation API, as browsers do (``workers.simulated``), and submit them; their annotators are marked
simulated. Prints what each worker did and a summary.
"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from sane.effort.policy import DEFAULT_BUDGET, DEFAULT_TARGET
from sane.effort.profiles import PROFILES
from workers.simulated import SimulationError, simulate
from workers.simulated.eyes import MIN_POINTS


class Command(BaseCommand):
    help = "Run simulated crowd workers on a project's open built-in publications (through the HTTP API)."

    def add_arguments(self, parser):
        parser.add_argument("--project", required=True)
        parser.add_argument("--workers", type=int, required=True, help="how many simulated workers")
        parser.add_argument("--profile", default="skilled", choices=sorted(PROFILES),
                            help="how well and how fast they see and act (sane.effort.profiles)")
        parser.add_argument("--seed", type=int, default=0, help="worker w uses seed + w")
        parser.add_argument("--server", default=None, help="the site's base URL (default: SANE_SITE_URL)")
        parser.add_argument("--target", type=float, default=DEFAULT_TARGET,
                            help=f"BEV IoU with what the worker sees that ends its edits (default {DEFAULT_TARGET})")
        parser.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                            help=f"actions at most per object (default {DEFAULT_BUDGET})")
        parser.add_argument("--min-points", type=int, default=MIN_POINTS,
                            help=f"points a reference box needs to be an object (the protocol's; default {MIN_POINTS})")

    def handle(self, *args, project, workers, profile, seed, server, target, budget, min_points, **options):
        verbose = int(options.get("verbosity", 1)) > 1
        try:
            summary = simulate(project, workers, profile=profile, seed=seed, server=server, target=target,
                               budget=budget, min_points=min_points, progress=self.stdout.write if verbose else None)
        except SimulationError as exc:
            raise CommandError(str(exc)) from exc
        for line in summary.lines():
            self.stdout.write(line)
        return None
