"""A project's model server: its precompute version, asking it for a frame's boxes, checking it.

A project with an enabled ``ModelServer`` gets its automatic proposals from the server: the
precompute version is ``ms<pk>:<the server's model_version>+<contract>`` (a new server, a new model
behind it or a new contract recomputes; the same ones never do), each frame job asks the server
before it writes anything, so a server that is down, slow, failing or answering nonsense leaves no
row and no file, and the server's ``status`` and ``status_message`` say what happened. The tracks
step then links and refines the server's boxes like the platform's own (``precompute_tracks``).
"""

from __future__ import annotations

import logging
import re

import numpy as np
from django.utils import timezone

from sane.boxes import points_in_boxes
from sane.errors import InputError
from sane.modelserver import CONTRACT_VERSION, Prediction, encode_points
from sane.modelserver.client import ModelServerClient, ModelServerError
from tasks.actions.frames import load_frame_points
from tasks.models import Frame, ModelServer, Project

log = logging.getLogger(__name__)

VERSION_RE = re.compile(r"^ms(\d+):")
UNCHECKED = "unchecked"


def enabled_server(project: Project | None) -> ModelServer | None:
    if project is None:
        return None
    return ModelServer.objects.filter(project=project, enabled=True).first()


def server_version(server: ModelServer) -> str:
    """The precompute version of the server's proposals (no network call)."""
    return f"ms{server.pk}:{(server.server_model_version or UNCHECKED)[:60]}+{CONTRACT_VERSION}"


def is_server_version(version: str) -> bool:
    return bool(VERSION_RE.match(version or ""))


def server_for_version(project: Project, version: str) -> ModelServer:
    match = VERSION_RE.match(version or "")
    server = ModelServer.objects.filter(project=project, pk=int(match.group(1))).first() if match else None
    if server is None:
        raise InputError(f"precompute version {version!r} names no model server of project {project}")
    return server


def client_for(server: ModelServer) -> ModelServerClient:
    return ModelServerClient(server.url, token=server.token, timeout=float(server.timeout_seconds),
                             retries=int(server.retries), max_concurrent=int(server.max_concurrent), name=server.name)


def server_classes(server: ModelServer) -> list[str]:
    return list(server.classes or server.project.ontology or [])


def frame_task(frame: Frame, points: np.ndarray) -> dict:
    """The contract's task of one frame: its points inline (float32, lossless), pose, sensor profile."""
    scene = frame.scene
    return {"id": f"frame-{frame.pk}", "data": {
        "points": encode_points(points, "float32"), "pose": frame.pose, "sensor": scene.sensor_profile,
        "timestamp": frame.timestamp,
        "frame": {"scene": scene.name, "index": frame.index, "frame_id": frame.frame_id}}}


def record_status(server: ModelServer, status: str, message: str = "", model_version: str | None = None) -> None:
    fields = {"status": status, "status_message": message[:2000], "checked_at": timezone.now()}
    if model_version is not None:
        fields["server_model_version"] = model_version[:60]
    ModelServer.objects.filter(pk=server.pk).update(**fields)
    for key, value in fields.items():
        setattr(server, key, value)


def ask_frame(server: ModelServer, frame: Frame, points: np.ndarray | None = None) -> Prediction:
    """The server's validated boxes of ``frame``; every failure is recorded on the server and raised
    as ``ModelServerError``. Point counts the server did not give are counted here."""
    if points is None:
        points = load_frame_points(frame)
    client = client_for(server)
    try:
        pred = client.predict([frame_task(frame, points)], server_classes(server), float(server.score_threshold),
                              server.server_model_version)[0]
    except ModelServerError as exc:
        record_status(server, exc.status, f"{frame}: {exc.reason}")
        log.warning("model server %s refused or failed on frame %s: %s", server.name, frame.pk, exc.status)
        raise ModelServerError(exc.status, f"model server {server.name!r}: {exc.reason}") from None
    missing = pred.point_counts < 0
    if missing.any():
        pred.point_counts[missing] = points_in_boxes(points[:, :3], pred.boxes[missing]).sum(axis=0)
    if server.status != ModelServer.Status.UP:
        record_status(server, ModelServer.Status.UP, "answering")
    return pred


def test_frame(server: ModelServer) -> Frame | None:
    """The frame a check sends: the first frame of the project's first scene."""
    return Frame.objects.filter(scene__project=server.project).select_related("scene").order_by("scene_id", "index") \
        .first()


def check_server(server: ModelServer) -> str:
    """``/health``, ``/setup`` (its model_version is stored: a new one is a new precompute version),
    then one test frame; returns what it found, raises ``ModelServerError`` (recorded) when it fails."""
    client = client_for(server)
    try:
        client.health()
        setup = client.setup(server.project.name, server_classes(server))
    except ModelServerError as exc:
        record_status(server, exc.status, exc.reason)
        raise
    version = str(setup["model_version"])[:60]
    record_status(server, ModelServer.Status.UP, "health UP", model_version=version)
    frame = test_frame(server)
    if frame is None:
        record_status(server, ModelServer.Status.UP, f"health UP, model {version}; no frame to test yet")
        return server.status_message
    pred = ask_frame(server, frame)
    counts = {}
    for cls in pred.classes:
        counts[cls] = counts.get(cls, 0) + 1
    found = ", ".join(f"{n} {c}" for c, n in sorted(counts.items())) or "no boxes"
    record_status(server, ModelServer.Status.UP, f"health UP, model {version}; test frame {frame}: {found}")
    return server.status_message
