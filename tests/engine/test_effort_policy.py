"""The simulated annotator's policy: edits reach the target, drawing works, choices follow the config."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from sane.configurations import CONFIGURATIONS, FEATURES, features_of, trackers_of
from sane.effort import (
    BASE_SECONDS,
    KINDS,
    PROFILES,
    Clock,
    annotate_object,
    choose_assist,
    correct_steps,
    costs,
    draw_steps,
    operations,
    seconds,
)
from sane.errors import InputError
from sane.iou import bev_iou

CAR = np.array([12.0, 3.0, -0.9, 4.2, 1.8, 1.5, 0.3])
PED = np.array([8.0, -3.0, -0.9, 0.8, 0.6, 1.7, 2.0])
CYC = np.array([15.0, 5.0, -0.9, 1.8, 0.6, 1.7, -1.2])
TRUCK = np.array([25.0, -6.0, -0.2, 9.0, 2.6, 3.3, 1.6])


def rng(seed=0):
    return np.random.default_rng(seed)


# --- configurations ---------------------------------------------------------------------------

def test_configurations_and_trackers():
    assert FEATURES == ("draw", "oneclick", "motion", "guided", "proposals", "tracks")
    assert features_of("auto") == FEATURES and features_of("full") == FEATURES[:-1]
    assert features_of("baseline") == ("draw",)
    assert trackers_of(features_of("baseline")) == ("copy",)
    assert trackers_of(features_of("oneclick")) == ("copy",)
    assert trackers_of(features_of("motion")) == ("copy", "motion")
    assert trackers_of(features_of("guided")) == ("copy", "motion", "guided")
    assert all(set(f) <= set(FEATURES) and "draw" in f for f in CONFIGURATIONS.values())
    with pytest.raises(InputError):
        features_of("everything")


# --- costs ------------------------------------------------------------------------------------

def test_every_kind_has_a_documented_positive_cost():
    required = {"click", "drag", "key", "accept", "carry", "class", "frame"}
    assert required <= set(KINDS)
    source = open(costs.__file__, encoding="utf-8").read()
    assert "Card, Moran & Newell 1980" in source
    for kind in KINDS:
        assert BASE_SECONDS[kind] > 0
        assert f'"{kind}"' in source  # each kind is written down with its reason beside it
        assert seconds(kind, PROFILES["crowd"]) > seconds(kind, PROFILES["skilled"])
    assert seconds("key") == pytest.approx(0.28)
    with pytest.raises(InputError):
        seconds("teleport")


def test_clock_places_mental_preparation_per_unit_and_homing_per_device_change():
    c = Clock(None, hand="keys")
    first = c.tick("key", ("move", 0, 1))
    again = c.tick("key", ("move", 0, 1))
    other = c.tick("key", ("rotate", 1))
    drag = c.tick("drag", ("drag",))
    assert first == pytest.approx(costs.K + costs.M)
    assert again == pytest.approx(costs.K)  # a run of one key is one unit
    assert other == pytest.approx(costs.K + costs.M)
    assert drag == pytest.approx(BASE_SECONDS["drag"] + costs.M + costs.H)


# --- operations mirror the tool ---------------------------------------------------------------

def test_operations_follow_the_tool():
    b = np.array([0.0, 0.0, 0.0, 4.0, 2.0, 1.5, np.pi / 2])
    moved = operations.key_move(b, 1, 0)
    assert moved[:2] == pytest.approx([0.0, 0.05])  # forward is along the heading
    grown = operations.drag_edges(b, "x+", 1.0, 0.0)
    assert grown[3] == pytest.approx(5.0) and grown[:2] == pytest.approx([0.0, 0.5])
    corner = operations.drag_edges(np.array([0, 0, 0, 4.0, 2.0, 1.5, 0.0]), "x-y+", -1.0, 1.0)
    assert corner[3:5] == pytest.approx([5.0, 3.0]) and corner[:2] == pytest.approx([-0.5, 0.5])
    drawn = operations.draw_rectangle(0, 0, 1, 3, -1, 1.6)
    assert drawn[3:5] == pytest.approx([3, 1]) and drawn[6] == pytest.approx(np.pi / 2)


# --- correct_steps ----------------------------------------------------------------------------

@pytest.mark.parametrize("seen", [CAR, PED, CYC, TRUCK])
def test_a_box_one_metre_off_reaches_the_target_in_few_steps(seen):
    box = operations.key_move(seen, 0, 0)
    box[0] += 1.0
    steps = correct_steps(box, seen, target=0.7, rng=rng())
    assert 1 <= len(steps) <= 4
    assert bev_iou(steps[-1].box, seen) >= 0.7
    assert all(s.op == "update" and s.box is not None and s.seconds > 0 and s.kind in KINDS for s in steps)


def test_an_exact_box_needs_no_step():
    assert correct_steps(CAR.copy(), CAR, rng=rng()) == []


def test_a_small_error_is_fixed_with_keys_not_drags():
    box = CAR.copy()
    box[3] -= 0.6
    box[6] += 0.05
    steps = correct_steps(box, CAR, target=0.9, rng=rng())
    assert steps and all(s.kind == "key" for s in steps)
    assert bev_iou(steps[-1].box, CAR) >= 0.9


def test_the_budget_is_respected():
    box = CAR.copy()
    box[:2] += 3.0
    box[6] += 1.0
    box[3] = 1.0
    steps = correct_steps(box, CAR, target=0.95, rng=rng(), budget=2)
    assert len(steps) <= 2
    assert correct_steps(box, CAR, rng=rng(), budget=0) == []


# --- draw_steps -------------------------------------------------------------------------------

@pytest.mark.parametrize("profile", ["skilled", "crowd"])
@pytest.mark.parametrize("seen", [CAR, PED, CYC, TRUCK])
def test_drawing_by_hand_reaches_the_target(seen, profile):
    for seed in range(5):
        steps = draw_steps(seen, profile, rng(seed), target=0.7)
        assert steps[0].op == "create" and steps[0].kind == "drag" and steps[0].action == "draw"
        assert bev_iou(steps[-1].box, seen) >= 0.7
        assert len(steps) <= 12


def test_same_seed_same_steps():
    a = draw_steps(TRUCK, "crowd", rng(3))
    b = draw_steps(TRUCK, "crowd", rng(3))
    assert [s.action for s in a] == [s.action for s in b]
    assert all(np.array_equal(x.box, y.box) for x, y in zip(a, b))


# --- choose_assist / annotate_object -----------------------------------------------------------

@pytest.mark.parametrize("name,first_frame,later", [
    ("baseline", "draw", "carry"),
    ("oneclick", "oneclick", "carry"),
    ("motion", "draw", "carry"),
    ("guided", "draw", "carry"),
    ("full", "proposal", "carry"),
])
def test_choose_assist_per_configuration(name, first_frame, later):
    f = features_of(name)
    assert choose_assist(f, has_previous=False, proposal_box=CAR, proposals_iou=0.8, can_click=True) == first_frame
    assert choose_assist(f, has_previous=True, proposal_box=CAR, proposals_iou=0.8, can_click=True) == later
    # no overlapping proposal: one-click where offered, else draw
    expect = "oneclick" if "oneclick" in f else "draw"
    assert choose_assist(f, has_previous=False, proposal_box=CAR, proposals_iou=0.2, can_click=True) == expect
    assert choose_assist(f, has_previous=False, can_click=False) == "draw"


def test_annotate_object_with_a_perfect_click_is_one_action():
    trace = annotate_object(features_of("oneclick"), CAR, cls="Car", click=CAR[:3],
                            oneclick_fn=lambda c: (CAR.copy(), "Car"), rng=rng())
    assert trace.assist == "oneclick" and trace.actions == 1 and trace.reached
    assert trace.steps[0].op == "oneclick" and trace.steps[0].click == pytest.approx(CAR[:3])
    wrong = annotate_object(features_of("oneclick"), CAR, cls="Car", click=CAR[:3],
                            oneclick_fn=lambda c: (CAR.copy(), "Van"), rng=rng())
    assert [s.op for s in wrong.steps] == ["oneclick", "class"] and wrong.class_name == "Car"


def test_a_failed_click_falls_back_to_drawing():
    trace = annotate_object(features_of("full"), CAR, cls="Car", click=CAR[:3], oneclick_fn=lambda c: None,
                            last_class="Car", rng=rng())
    assert trace.failed == ["oneclick"] and trace.assist == "draw" and trace.reached
    assert trace.steps[0].op == "oneclick" and trace.steps[0].box is None
    assert trace.steps[1].op == "create"


def test_proposals_and_carry():
    near = CAR.copy()
    near[0] += 0.3
    trace = annotate_object(features_of("full"), CAR, cls="Car", proposals=np.array([PED, near]),
                            proposal_classes=["Pedestrian", "Car"], rng=rng())
    assert trace.assist == "proposal" and trace.steps[0].proposal_index == 1 and trace.actions == 1
    moved = CAR.copy()
    moved[1] += 1.0
    carried = annotate_object(features_of("baseline"), CAR, cls="Car", previous_box=moved, rng=rng())
    assert carried.assist == "carry" and carried.steps[0].op == "carry" and carried.reached
    tracked = annotate_object(features_of("guided"), CAR, cls="Car", previous_box=moved,
                              carry_fn=lambda: CAR.copy(), rng=rng())
    assert tracked.actions == 1 and tracked.actions < carried.actions


def test_importing_the_policy_loads_no_torch():
    code = "import sys, sane.effort, sane.configurations; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _one_key(prev: np.ndarray, box: np.ndarray, action: str) -> bool:
    """Whether ``box`` is ``prev`` after one press of a key of ``action`` (what a driver replays)."""
    if action == "move":
        cands = [operations.key_move(prev, dx, dy) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    elif action == "rotate":
        cands = [operations.key_turn(prev, t) for t in (1, -1)]
    else:
        cands = [operations.key_resize(prev, a, s) for a in (0, 1) for s in (1, -1)]
    return any(np.allclose(c, box, atol=1e-9) for c in cands)


@pytest.mark.parametrize("seed", range(4))
def test_every_step_is_one_operation_of_the_tool(seed):
    """A driver replaying the steps with the tool's own operations lands on the same boxes."""
    steps = draw_steps(TRUCK, "crowd", rng(seed), target=0.9)
    prev = steps[0].box
    for s in steps[1:]:
        if s.kind == "key":
            assert _one_key(prev, s.box, s.action)
        else:
            changed = np.flatnonzero(~np.isclose(prev, s.box, atol=1e-12))
            allowed = {"drag move": {0, 1}, "drag rotate": {6}}.get(s.action, {0, 1, 3, 4})
            assert set(changed) <= allowed, (s.action, changed)
            assert s.box[2] == prev[2] and s.box[5] == prev[5]  # BEV edits leave the height alone
        prev = s.box
