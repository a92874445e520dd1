"""Read limits: how many points a frame and how many bytes a point file may have, and whether a JSON
scene may name files outside its own folder.

Checked before a file is read whole (the size from ``stat``, the point count from the size or the
header), so a huge or hostile file is refused at once, naming the file, the value and the limit.
The platform passes its settings (``SANE_MAX_POINTS_PER_FRAME``, ``SANE_MAX_POINT_FILE_BYTES``);
everything else gets the defaults. ``json_inside_folder`` (the platform sets it) refuses a JSON scene
entry that is absolute, holds ``..`` or resolves (symlinks followed) outside the JSON file's folder;
it is off by default because ``write_json_scene`` without ``points_dir`` writes references to the
source files, for local use.
"""

from __future__ import annotations

from dataclasses import dataclass

from sane.errors import InputError

DEFAULT_MAX_POINTS = 2_000_000
DEFAULT_MAX_FILE_BYTES = 200 * 1024 * 1024  # 200 MiB


@dataclass(frozen=True)
class ReadLimits:
    """The most points per frame and bytes per point file a reader accepts."""

    max_points: int = DEFAULT_MAX_POINTS
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES
    json_inside_folder: bool = False

    def __post_init__(self):
        for name in ("max_points", "max_file_bytes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"read limit {name} must be a positive integer, got {value!r}")

    def check_points(self, n: int, path=None) -> None:
        if n > self.max_points:
            raise InputError(f"has {n:,} points, more than the limit of {self.max_points:,} "
                             "(SANE_MAX_POINTS_PER_FRAME)", path)

    def check_bytes(self, size: int, path=None, what: str = "point file") -> None:
        if size > self.max_file_bytes:
            raise InputError(f"{what} has {size:,} bytes, more than the limit of "
                             f"{self.max_file_bytes:,} (SANE_MAX_POINT_FILE_BYTES)", path)


DEFAULT_LIMITS = ReadLimits()


def limits_or_default(limits: ReadLimits | None) -> ReadLimits:
    return DEFAULT_LIMITS if limits is None else limits
