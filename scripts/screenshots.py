"""Make the README's screenshots (docs/screenshots/*.png) of the annotation tool.

They come from the browser test of one worker's session on the real KITTI sequence 0006
(tests/browser/test_annotation_tool.py), run with its screenshots pointed at the output folder
(``SANE_SCREENSHOT_DIR``); a plain test run writes them to a temporary folder only. Needs Chromium
(scripts/ensure-chromium.sh) and the real data (``SANE_DATA_DIR``, default ../shared/data).

    python scripts/screenshots.py [--out DIR] [-- extra pytest arguments]

``make screenshots`` runs it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEST = "tests/browser/test_annotation_tool.py::test_annotate_a_sequence_in_chromium"
SHOTS = ["help.png", "one-click.png", "next-frame.png", "offline.png", "submitted.png"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots",
                        help="folder (default docs/screenshots)")
    parser.add_argument("pytest_args", nargs="*", help="passed on to pytest (after --)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from tests.conftest import shared_data_dir

    data = shared_data_dir()
    if not (data / "kitti").is_dir():
        print(f"screenshots: the real data is not at {data} (set SANE_DATA_DIR): the README shows a real "
              "KITTI frame", file=sys.stderr)
        return 2
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    env = {**os.environ, "SANE_SCREENSHOT_DIR": str(out)}
    cmd = [sys.executable, "-m", "pytest", TEST, "-q", "-p", "no:cacheprovider", "-rs", *args.pytest_args]
    rc = subprocess.call(cmd, cwd=ROOT, env=env)
    if rc:
        return rc
    stale = [name for name in SHOTS if not (out / name).is_file() or (out / name).stat().st_mtime < started]
    if stale:  # the test was skipped (no Chromium?) or no longer takes these
        print(f"screenshots: not written: {', '.join(stale)}", file=sys.stderr)
        return 1
    for name in SHOTS:
        print(f"wrote {(out / name).relative_to(ROOT) if out.is_relative_to(ROOT) else out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
