"""The cost of looking: finding the next object, checking a box, deciding each parameter by hand."""

from __future__ import annotations

import numpy as np
import pytest

from sane.effort import Clock, annotate_object, costs, get_profile
from sane.effort.correct import DRAW_DECISIONS
from sane.effort.paper import PAPER_SECONDS, fit_time_scale, paper_comparison, scaled
from sane.errors import InputError

CAR = np.array([12.0, 3.0, -0.9, 4.2, 1.8, 1.5, 0.3])


def test_a_shown_object_is_found_with_one_look():
    shown = costs.search_seconds(20, 5, shown=True)
    assert shown == pytest.approx(costs.SEARCH_FIXATION)
    assert costs.search_seconds(20, 5, shown=False) > shown
    # more objects to look through, fewer still to find: longer
    assert costs.search_seconds(30, 5, False) > costs.search_seconds(20, 5, False) > costs.search_seconds(20, 10, False)
    # the last of a frame's 9 objects: half the frame looked through on average
    assert costs.search_seconds(9, 1, False) == pytest.approx(5 * costs.SEARCH_FIXATION)
    assert costs.search_seconds(9, 1, False, get_profile("crowd")) > costs.search_seconds(9, 1, False)


def test_a_configuration_that_shows_a_proposal_saves_the_search():
    """The same object and seen box: shown as a proposal it is found at once; with one-click it is
    searched for first. The checks of the assist's box are the same."""
    search = (12, 3)
    common = dict(cls="Car", click=CAR[:3], oneclick_fn=lambda _c: (CAR.copy(), "Car"), search=search,
                  rng=np.random.default_rng(0))
    by_proposal = annotate_object(("draw", "oneclick", "proposals"), CAR, proposals=CAR[None].copy(),
                                  proposal_classes=["Car"], **common)
    by_click = annotate_object(("draw", "oneclick"), CAR, **common)
    assert by_proposal.assist == "proposal" and by_click.assist == "oneclick"
    assert by_click.looking - by_proposal.looking == pytest.approx(
        costs.search_seconds(*search, shown=False) - costs.search_seconds(*search, shown=True))
    # a carried box is shown too
    carried = annotate_object(("draw",), CAR, cls="Car", previous_box=CAR.copy(), search=search)
    assert carried.assist == "carry"
    assert carried.looking == pytest.approx(costs.search_seconds(*search, True) + costs.check_seconds("assist"))
    # looking is time, not actions
    assert carried.seconds == pytest.approx(sum(s.seconds for s in carried.steps) + carried.looking)


def test_an_assists_box_is_checked_in_every_view_a_drawn_one_in_the_side_view():
    assert costs.check_seconds("assist") == pytest.approx(3 * costs.LOOK)
    assert costs.check_seconds("draw") == pytest.approx(costs.LOOK)
    with pytest.raises(InputError):
        costs.check_seconds("teleport")
    drawn = annotate_object(("draw",), CAR, cls="Car", search=None)
    assert drawn.assist == "draw" and drawn.looking == pytest.approx(costs.check_seconds("draw"))


def test_drawing_decides_three_parameters_by_hand():
    clock = Clock()
    assert clock.tick("drag", ("draw",), decisions=DRAW_DECISIONS) == pytest.approx(
        costs.BASE_SECONDS["drag"] + DRAW_DECISIONS * costs.M)
    assert Clock().tick("drag", ("drag",)) == pytest.approx(costs.BASE_SECONDS["drag"] + costs.M)
    # a run of the same key is one decision, whatever the count
    keys = Clock(hand="keys")
    first, second = keys.tick("key", ("move", 0, 1)), keys.tick("key", ("move", 0, 1))
    assert first == pytest.approx(costs.K + costs.M) and second == pytest.approx(costs.K)


def test_the_scale_fit_leaves_every_ratio_unchanged():
    model = {"baseline": 9.7, "oneclick": 6.1, "motion": 5.0, "guided": 4.4, "full": 4.2}
    scale = fit_time_scale(model["baseline"])
    assert scaled(model["baseline"], scale) == pytest.approx(PAPER_SECONDS["skilled"]["baseline"], abs=0.01)
    one, other = paper_comparison(model, "crowd", scale), paper_comparison(model, "crowd", 1.0)
    for name in model:
        assert one[name]["model_ratio"] == other[name]["model_ratio"] == round(model[name] / model["baseline"], 3)
        assert one[name]["model_seconds"] == pytest.approx(other[name]["model_seconds"] * scale, abs=0.02)
        assert one[name]["paper_seconds"] == PAPER_SECONDS["crowd"][name]
    assert one["full"]["paper_ratio"] == round(14.44 / 42.10, 3)
    with pytest.raises(InputError):
        fit_time_scale(0.0)
