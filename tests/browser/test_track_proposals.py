"""Whole-track pre-labels in the auto tool (headless Chromium, live server; KITTI sequence 0006 where the
shared data is, else a synthetic street): the task's track proposals listed doubtful first, Shift+N goes to
the next one, Shift+X rejects it (hidden; one undo brings it back), Shift+Enter accepts one (its boxes on
all its frames, one undo removes them all), an edit of an accepted box makes its frame a keyframe and the
frames around it follow (decaying to the next keyframe or the track's end). Decisions and boxes reach the
database through the sync queue and come back on a reload, in a fresh browser too."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tasks.models import AnnotationEvent, AnnotationTask, Box, Proposal
from tests.browser.test_annotation_tool import VIEWPORT, crowd_assignment, open_tool, state, wait_saved
from tests.browser.test_track_tools import _goto, _ref

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

FRAMES = range(5)
STEP = 0.05  # one key press moves a box 5 cm (actions.js)


def _store_tracks(tool_scene) -> dict[int, dict[int, list[float]]]:
    """Two track proposals over frames 0-4: the reference car (confident, a Car), and a doubtful one 8 m
    beside it of a class the ontology lacks. Returns {key: {frame: box}}."""
    tracks: dict[int, dict[int, list[float]]] = {7: {}, 3: {}}
    for i in FRAMES:
        ref = _ref(tool_scene, i)
        assert ref is not None, f"the reference car has no box on frame {i}"
        car = [float(v) for v in ref.as_array()]
        tracks[7][i] = car
        tracks[3][i] = [car[0], car[1] + 8.0, *car[2:]]
    for key, score, cls in ((7, 0.9, "Car"), (3, 0.55, "Hovercraft")):
        for i, box in tracks[key].items():
            Proposal.objects.create(frame=tool_scene.scene.frames.get(index=i), kind=Proposal.Kind.TRACK,
                                    ordinal=key, track_key=key, class_name=cls, score=score, point_count=80,
                                    model_name="autolabel", model_version="browser-test",
                                    **dict(zip(Proposal.GEOMETRY_FIELDS, box, strict=True)))
    return tracks


def _tracks(page) -> dict[int, dict]:
    return {t["key"]: t for t in state(page)["trackProposals"]["tracks"]}


def _track_boxes(page, track_id) -> dict[int, dict]:
    return {b["frame"]: b for b in state(page)["boxes"] if b["track_id"] == track_id}


def _moved(box, along, left, w=1.0):
    """The box moved by w * (along, left) in its own frame."""
    c, s = math.cos(box[6]), math.sin(box[6])
    return [box[0] + w * (c * along - s * left), box[1] + w * (s * along + c * left), *box[2:]]


def _boxes_are(page, track_id, expected: dict[int, list[float]]):
    shown = _track_boxes(page, track_id)
    assert sorted(shown) == sorted(expected)
    for f, box in expected.items():
        np.testing.assert_allclose(shown[f]["box"], box, atol=1e-6, err_msg=f"frame {f}")


def _wait_loaded(page):
    page.wait_for_function("saneTool.state().trackProposals.loaded", timeout=30_000)


def test_accept_reject_and_edit_a_track(chromium, live_server, tool_scene):
    from workers.links import annotation_path

    if tool_scene.scene.frames.count() < len(FRAMES):
        pytest.skip("the scene needs 5 frames")
    proposals = _store_tracks(tool_scene)
    task = AnnotationTask.objects.create(scene=tool_scene.scene, frame_start=0, frame_end=4)
    assignment = crowd_assignment(task, "tracks-1")
    assignment.tool_config = "auto"
    assignment.save()
    url = live_server.url + annotation_path(assignment)
    errors: list[str] = []
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, url, errors)
    assert "Accept the highlighted track" in page.locator("#help-keys").inner_text()
    page.keyboard.press("Escape")  # the help of the first visit
    _wait_loaded(page)

    # the panel lists the task's tracks, doubtful first; the hint line offers Shift+N
    assert [t["key"] for t in state(page)["trackProposals"]["tracks"]] == [3, 7]
    items = page.locator("#track-list li")
    assert items.count() == 2 and "55%" in items.nth(0).inner_text() and "doubtful" in items.nth(0).inner_text()
    assert "Car · 90%" in items.nth(1).inner_text()
    assert "Shift+N next track to check (2)" in page.locator("#hint-line").inner_text()
    assert sorted(state(page)["trackProposals"]["shown"]) == [3, 7]

    # Shift+N: the doubtful one first, highlighted; Shift+X rejects it: hidden, no box written
    page.keyboard.press("Shift+N")
    page.wait_for_function("saneTool.state().trackProposals.highlighted === 3")
    assert "Shift+Enter accept the track" in page.locator("#hint-line").inner_text()
    page.keyboard.press("Shift+X")
    assert _tracks(page)[3]["decision"] == "rejected" and state(page)["trackProposals"]["shown"] == [7]
    assert not state(page)["boxes"]
    page.keyboard.press("Control+z")  # one undo brings it back
    assert _tracks(page)[3]["decision"] is None and sorted(state(page)["trackProposals"]["shown"]) == [3, 7]
    page.keyboard.press("Control+Shift+z")
    assert _tracks(page)[3]["decision"] == "rejected"

    # Shift+N: the next undecided track; Shift+Enter accepts it on all its frames, one undo step
    page.keyboard.press("Shift+N")
    page.wait_for_function("saneTool.state().trackProposals.highlighted === 7")
    page.keyboard.press("Shift+Enter")
    accepted = _tracks(page)[7]
    assert accepted["decision"] == "accepted"
    track = accepted["track_id"]
    made = _track_boxes(page, track)
    assert sorted(made) == list(FRAMES) and len(state(page)["boxes"]) == len(FRAMES)
    assert all(b["source"] == "track" and b["class_name"] == "Car" and b["interpolated"] for b in made.values())
    _boxes_are(page, track, proposals[7])
    assert state(page)["trackProposals"]["shown"] == []
    page.keyboard.press("Control+z")  # one undo removes them all
    assert not state(page)["boxes"] and _tracks(page)[7]["decision"] is None
    page.keyboard.press("Control+Shift+z")
    assert {b["uid"] for b in state(page)["boxes"]} == {b["uid"] for b in made.values()}
    assert _tracks(page)[7]["decision"] == "accepted"

    # an edit on frame 2 (W: 5 cm forward): a keyframe; with no other keyframe the correction holds on
    # every other frame of the track (a pre-label's error is mostly the track's own)
    _goto(page, 2)
    assert state(page)["selected"] == made[2]["uid"]
    page.keyboard.press("w")
    after_w = {f: _moved(proposals[7][f], STEP, 0) for f in FRAMES}
    _boxes_are(page, track, after_w)
    assert [f for f, b in sorted(_track_boxes(page, track).items()) if not b["interpolated"]] == [2]
    page.keyboard.press("Control+z")  # the edit and its re-fit are one undo step
    _boxes_are(page, track, proposals[7])
    assert all(b["interpolated"] for b in _track_boxes(page, track).values())
    page.keyboard.press("Control+Shift+z")
    _boxes_are(page, track, after_w)

    # an edit on frame 4 (D: 5 cm to the right): frame 3, between it and the keyframe on frame 2, follows
    # by half; the keyframe is kept, frames 0 and 1 (beyond it) too
    _goto(page, 4)
    page.keyboard.press("d")
    after_d = {**after_w, 3: _moved(after_w[3], 0, -STEP, 0.5), 4: _moved(after_w[4], 0, -STEP)}
    _boxes_are(page, track, after_d)
    assert [f for f, b in sorted(_track_boxes(page, track).items()) if not b["interpolated"]] == [2, 4]

    # everything reached the database: the boxes, the decisions and the events
    wait_saved(page)
    rows = Box.objects.filter(assignment=assignment, deleted=False).select_related("frame")
    stored = {b.frame.index: b for b in rows}
    assert sorted(stored) == list(FRAMES)
    for f, row in stored.items():
        np.testing.assert_allclose(row.as_array(), after_d[f], atol=1e-6)
        assert row.source == "track" and row.track_id == track and row.interpolated == (f not in (2, 4))
    kinds = list(AnnotationEvent.objects.filter(assignment=assignment, kind__startswith="track_").order_by("pk")
                 .values_list("kind", "data__track_key"))
    assert kinds == [("track_reject", 3), ("track_reopen", 3), ("track_reject", 3),
                     ("track_accept", 7), ("track_reopen", 7), ("track_accept", 7)]
    accept = AnnotationEvent.objects.filter(assignment=assignment, kind="track_accept").first()
    assert accept.data["frames"] == list(FRAMES) and accept.data["track_id"] == track

    # a reload: the decisions, the boxes and the undo history are back (one undo takes back the last edit)
    page.reload()
    page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
    _wait_loaded(page)
    assert _tracks(page)[3]["decision"] == "rejected" and _tracks(page)[7]["decision"] == "accepted"
    assert state(page)["trackProposals"]["shown"] == []
    _boxes_are(page, track, after_d)
    page.keyboard.press("Control+z")
    _boxes_are(page, track, after_w)
    page.keyboard.press("Control+Shift+z")
    wait_saved(page)
    context.close()

    # a fresh browser (nothing kept locally) gets the same from the server
    context = chromium.new_context(viewport=VIEWPORT)
    page = open_tool(context, url, errors)
    _wait_loaded(page)
    assert _tracks(page)[3]["decision"] == "rejected" and _tracks(page)[7]["decision"] == "accepted"
    assert "1 to check" not in page.locator("#track-count").inner_text()
    assert "(0 to check of 2)" in page.locator("#track-count").inner_text()
    _boxes_are(page, track, after_d)
    context.close()
    assert not errors, errors
