"""The auto tool in the effort model: whole tracks accepted with one action, edits re-fit the later frames."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sane.configurations import features_of
from sane.effort import annotate_object
from sane.effort.autotracks import ShownTracks, refit_after_edit, tracks_from_answer
from sane.iou import bev_iou

AUTO, FULL = features_of("auto"), features_of("full")
CAR = np.array([12.0, 3.0, -0.9, 4.2, 1.8, 1.5, 0.0])


def track(key, frames, boxes, confidence=0.9, cls="Car"):
    return SimpleNamespace(track_id=key, frames=np.asarray(frames), boxes=np.asarray(boxes, dtype=np.float64),
                           class_name=cls, confidence=confidence)


def drive(n=5, x0=10.0, dx=1.0):
    return np.array([[x0 + dx * k, 3.0, -0.9, 4.0, 1.8, 1.5, 0.0] for k in range(n)])


def test_an_edit_refits_the_later_frames_and_keeps_the_earlier_ones():
    boxes = drive(5)
    edited = boxes[1].copy()
    edited[1] += 0.4  # 40 cm to the left
    edited[3] += 0.5  # and half a metre longer
    out = refit_after_edit(boxes, 1, edited)
    assert np.allclose(out[0], boxes[0])  # before the keyframe: done already
    assert np.allclose(out[1], edited)
    assert np.allclose(out[2:, 3], 4.5)  # one size for a rigid object: the whole rest of the track
    assert np.allclose(out[2:, 1] - boxes[2:, 1], 0.4)  # no keyframe after: the correction holds
    assert np.allclose(out[2:, 0], boxes[2:, 0])


def test_the_offset_follows_each_box_s_own_axes():
    boxes = drive(3)
    boxes[2, 6] = np.pi / 2  # the car has turned by the last frame
    edited = boxes[0].copy()
    edited[0] += 0.3  # 30 cm forward, along its heading
    out = refit_after_edit(boxes, 0, edited)
    assert out[2, 1] - boxes[2, 1] == pytest.approx(0.3)  # forward is +y once it faces +y
    assert out[2, 0] == pytest.approx(boxes[2, 0])


def test_shown_tracks_offer_accept_reject_and_hide_the_unlikely():
    labels = SimpleNamespace(tracks=[track(1, range(5), drive(5)), track(2, [2, 3], drive(2, x0=30.0), 0.6),
                                     track(3, [0], drive(1, x0=50.0), 0.1)])
    shown = ShownTracks(labels)
    assert sorted(shown.tracks) == [1, 2]  # under the shown score: never offered
    assert shown.undecided_on(2) == [2, 1]  # doubtful first
    key, iou = shown.offer(2, drive(5)[2])
    assert key == 1 and iou == pytest.approx(1.0)
    shown.accept(1, owner=7)
    assert shown.accepted_for(7) == 1 and shown.undecided_on(2) == [2]
    shown.reject(2)
    assert shown.undecided_on(3) == [] and shown.offer(3, drive(2, x0=30.0)[1]) == (None, 0.0)
    moved = drive(5)[3] + np.array([0.3, 0, 0, 0, 0, 0, 0])
    shown.edited(1, 3, moved)
    assert np.allclose(shown.box(1, 3)[0], moved) and shown.box(1, 4)[0][0] == pytest.approx(14.0 + 0.3)


def test_the_platform_answer_reads_as_tracks():
    answer = [{"key": 4, "class_name": "Van", "confidence": 0.7,
               "frames": [{"frame": 3, "box": list(CAR), "point_count": 80}, {"frame": 4, "box": list(CAR),
                                                                              "point_count": 75}]}]
    shown = ShownTracks(tracks_from_answer(answer), min_confidence=0.0)
    assert shown.undecided_on(4) == [4] and shown.box(4, 3)[1] == "Van" and shown.box(4, 5) is None


def test_an_offered_track_is_accepted_with_one_action():
    trace = annotate_object(AUTO, CAR, cls="Car", track_offer=(CAR.copy(), "Car", 1.0))
    assert trace.assist == "track" and [s.op for s in trace.steps] == ["accept_track"]
    # full has no tracks: the same offer is not taken
    assert annotate_object(FULL, CAR, cls="Car", track_offer=(CAR.copy(), "Car", 1.0)).assist == "draw"
    # a track on something else (IoU under the accept rule) is not taken
    assert annotate_object(AUTO, CAR, cls="Car", track_offer=(CAR + [3, 0, 0, 0, 0, 0, 0], "Car", 0.2)).assist == "draw"


def test_a_right_box_of_an_accepted_track_costs_no_action_and_a_wrong_one_is_selected_and_edited():
    right = annotate_object(AUTO, CAR, cls="Car", track_fn=lambda: (CAR.copy(), None))
    assert right.assist == "track" and right.actions == 0 and right.looking > 0  # it is looked at all the same
    off = CAR + np.array([0.8, 0.4, 0, 0, 0, 0, 0])
    wrong = annotate_object(AUTO, CAR, cls="Car", track_fn=lambda: (off, None))
    assert wrong.steps[0].op == "select" and wrong.actions > 1
    assert bev_iou(wrong.box, CAR) >= 0.7 and wrong.reached

