"""A worker accepts a proposal that a project's model server gave (issue 31): the reference server
(``python -m sane.serve``, a real process on 127.0.0.1) answers the precompute of frame 0; the tool
shows its boxes, J highlights one, Enter accepts it, and the saved box is the server's."""

from __future__ import annotations

import numpy as np

from tasks.actions import precompute
from tasks.actions.model_servers import check_server
from tasks.models import AnnotationTask, Box, ModelServer, Proposal
from tests.browser.test_annotation_tool import crowd_assignment, open_tool, state, wait_saved
from tests.platform.model_server import reference_server


def test_a_worker_accepts_a_model_servers_proposal(chromium, live_server, tool_scene):
    scene = tool_scene.scene
    with reference_server() as url:
        server = ModelServer.objects.create(project=scene.project, name="team-detector", url=url)
        check_server(server)
        task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=min(scene.frames.count() - 1, 4))
        precompute.precompute_frame(scene.frames.get(index=0).pk, precompute.model_version(scene.project))
    from_server = Proposal.objects.filter(frame__scene=scene, frame__index=0, kind="auto")
    assert from_server.exists() and set(from_server.values_list("model_name", flat=True)) == {"team-detector"}
    assignment = crowd_assignment(task, "server")
    context = chromium.new_context(viewport={"width": 1440, "height": 900})
    errors: list[str] = []
    from workers.links import annotation_path

    page = open_tool(context, live_server.url + annotation_path(assignment), errors)
    page.keyboard.press("Escape")
    page.wait_for_function("saneTool.state().proposals.length > 0", timeout=30_000)
    shown = state(page)["proposals"]
    ids = set(from_server.values_list("pk", flat=True))
    assert {p["id"] for p in shown} <= ids  # every box shown is one the server gave
    page.keyboard.press("j")
    assert state(page)["highlightedProposal"] == shown[0]["id"]
    page.keyboard.press("Enter")
    (box,) = state(page)["boxes"]
    assert box["source"] == "proposal"
    np.testing.assert_allclose(box["box"], shown[0]["box"], atol=1e-6)
    wait_saved(page)
    (row,) = Box.objects.filter(assignment=assignment, deleted=False)
    accepted = Proposal.objects.get(pk=shown[0]["id"])
    assert row.source == "proposal" and accepted.model_name == "team-detector"
    np.testing.assert_allclose(row.as_array(), accepted.as_array(), atol=1e-4)
    context.close()
    assert not errors, errors
