"""``python -m sane.bench NAME [--json FILE] ...``: one entry point for every benchmark.

Each benchmark lives in its own module ``sane.bench.<name>`` exposing ``add_arguments(parser)``
and ``run(args) -> dict``; the module is imported only when its benchmark is asked for.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from sane.errors import SaneError

BENCHMARKS = {
    "autolabel": "sane.bench.autolabel",
    "effort": "sane.bench.effort",
    "interpolation": "sane.bench.interpolation",
    "iou": "sane.bench.iou",
    "oneclick": "sane.bench.oneclick",
    "projection": "sane.bench.projection",
    "proposals": "sane.bench.proposals",
    "segmentation": "sane.bench.segmentation",
    "tracking": "sane.bench.tracking",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sane.bench")
    sub = parser.add_subparsers(dest="name", required=True)
    modules = {}
    for name, module_name in BENCHMARKS.items():
        p = sub.add_parser(name)
        p.add_argument("--json", metavar="FILE", help="also write the result object to FILE")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        module.add_arguments(p)
        modules[name] = module
    args = parser.parse_args(argv)
    if args.name not in modules:
        parser.error(f"benchmark {args.name!r} is not built yet")
    try:
        result = modules[args.name].run(args)
    except SaneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    line = json.dumps(result, sort_keys=False)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(line + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
