"""One training job per project at a time, held by the process itself: when it dies (SIGKILL
included) the lock goes with it, so a redelivered job can take over without anyone cleaning up.

PostgreSQL: a session advisory lock on the job's database connection (ended with the connection).
SQLite (the embedded default): an exclusive ``flock`` on a file under SANE_VAR_DIR (ended with the
process's file descriptors).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from django.conf import settings
from django.db import connection

LOCK_NAMESPACE = 190019  # the first key of pg_try_advisory_lock(int, int): "training", the second is the project


@contextlib.contextmanager
def project_lock(project_id: int):
    """Yields True when this process now holds the project's training lock, False when another does."""
    if connection.vendor == "postgresql":
        with connection.cursor() as cur:
            cur.execute("SELECT pg_try_advisory_lock(%s, %s)", [LOCK_NAMESPACE, int(project_id)])
            held = bool(cur.fetchone()[0])
        try:
            yield held
        finally:
            if held:
                with connection.cursor() as cur:
                    cur.execute("SELECT pg_advisory_unlock(%s, %s)", [LOCK_NAMESPACE, int(project_id)])
        return
    folder = Path(getattr(settings, "VAR_DIR", None) or os.environ.get("SANE_VAR_DIR") or ".") / "locks"
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / f"training-project-{int(project_id)}.lock", os.O_RDWR | os.O_CREAT, 0o600)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            held = True
        except BlockingIOError:
            held = False
        yield held
    finally:
        os.close(fd)  # releases the flock when held
