"""Editing a box towards what the annotator sees, with the tool's own keys and drags.

What a sensible person does, as a rule: look at the box against the object, pick the one edit that
buys the most overlap per second, do it, look again. The edits on offer are those of the tool
(``sane.effort.operations``): a run of one nudge key (move along or across the heading, turn,
longer/shorter, wider/narrower: as many presses as that error needs), or one drag (the box to the
object's centre, the handle to its heading, an edge or a corner to the object's edge). A drag is
only considered for an error larger than twice the annotator's drag precision: below that a person
knows their hand is not better than the error and uses the keys. Each candidate is judged by the
BEV IoU it would give with the seen box (noise-free, as the person expects it) over its modelled
time, looking one edit ahead (a box turned 90 degrees off needs the turn first, though the turn
alone gains little); a chosen drag then lands with the profile's drag noise, a key press exactly. Key runs stop at
the press that reaches the target. Heading is compared modulo pi: BEV IoU (the stopping rule)
does not see which end is the front.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import wrap_yaw
from sane.effort import operations as ops
from sane.effort.costs import BASE_SECONDS, DEVICE, Clock, H, M
from sane.effort.profiles import get_profile
from sane.effort.steps import Step
from sane.iou import bev_iou, bev_iou_paired

DEFAULT_TARGET = 0.7
# A safety stop, not a behaviour: no sensible sequence needs this many actions for one object
# (a hand-drawn box typically takes under 10); it ends an edit loop that cannot get closer.
DEFAULT_BUDGET = 40
DRAG_MIN_SIGMAS = 2.0  # a drag fixes only errors above this many drag sigmas
# A drawn rectangle decides three parameters by hand at once (position, length, width): one M each.
DRAW_DECISIONS = 3


@dataclass
class _Plan:
    action: str  # the tool's name for the edit
    kind: str  # "key" or "drag"
    unit: tuple  # KLM unit: presses of the same key share one M
    presses: int
    final: np.ndarray  # noise-free box after the whole plan
    press: object = None  # key: box -> box after one press
    drag: object = None  # drag: (box, rng) -> box where the noisy drag lands


def _yaw_error(box: np.ndarray, seen: np.ndarray) -> float:
    """Turn that aligns box with seen, modulo pi, in [-pi/2, pi/2)."""
    return float(np.mod(seen[6] - box[6] + np.pi / 2, np.pi) - np.pi / 2)


def _key_plans(box, seen, offset, yaw_err, left: int) -> list[_Plan]:
    """One run of each nudge key, as many presses as its error needs (``final`` in closed form)."""
    plans = []
    if left <= 0:
        return plans
    for axis, err in enumerate(offset):
        n = min(round(abs(err) / ops.STEP), left)
        if n:
            sign = 1 if err > 0 else -1
            d = (sign, 0) if axis == 0 else (0, sign)
            plans.append(_Plan("move", "key", ("move", axis, sign), n, ops.key_move(box, d[0] * n, d[1] * n),
                               press=lambda b, d=d: ops.key_move(b, *d)))
    n = min(round(abs(yaw_err) / ops.TURN), left)
    if n:
        sign = 1 if yaw_err > 0 else -1
        plans.append(_Plan("rotate", "key", ("rotate", sign), n, ops.key_turn(box, sign * n),
                           press=lambda b, s=sign: ops.key_turn(b, s)))
    for axis in (0, 1):
        err = seen[3 + axis] - box[3 + axis]
        n = min(round(abs(err) / ops.STEP), left)
        if n:
            sign = 1 if err > 0 else -1
            final = box.copy()
            final[3 + axis] = max(ops.MIN_SIDE, box[3 + axis] + sign * n * ops.STEP)
            plans.append(_Plan("resize", "key", ("resize", axis, sign), n, final,
                               press=lambda b, a=axis, s=sign: ops.key_resize(b, a, s)))
    return plans


def _drag_plans(box, seen, offset, yaw_err, sigma: float) -> list[_Plan]:
    plans = []
    gate = DRAG_MIN_SIGMAS * sigma
    if np.hypot(*offset) > gate:
        plans.append(_Plan("drag move", "drag", ("drag",), 1, ops.drag_move(box, seen[0], seen[1]),
                           drag=lambda b, rng: ops.drag_move(b, *(seen[:2] + rng.normal(0.0, sigma, 2)))))
    radius = ops.handle_radius(box)
    if abs(yaw_err) * radius > gate:
        goal = box[6] + yaw_err
        noise = np.arctan(sigma / radius)
        plans.append(_Plan("drag rotate", "drag", ("drag",), 1, ops.drag_rotate(box, goal),
                           drag=lambda b, rng: ops.drag_rotate(b, goal + rng.normal(0.0, noise))))
    # where the seen box's edges are in this box's frame (taken as aligned, as a person sees it)
    deltas = {
        "x+": offset[0] + seen[3] / 2 - box[3] / 2, "x-": -(offset[0] - seen[3] / 2 + box[3] / 2),
        "y+": offset[1] + seen[4] / 2 - box[4] / 2, "y-": -(offset[1] - seen[4] / 2 + box[4] / 2),
    }
    big = {e: abs(d) > gate for e, d in deltas.items()}
    for mode in ops.EDGES + ops.CORNERS:
        parts = [mode[i:i + 2] for i in range(0, len(mode), 2)]
        if not all(big[p] for p in parts):
            continue
        dx = sum(deltas[p] * (1 if p[1] == "+" else -1) for p in parts if p[0] == "x")
        dy = sum(deltas[p] * (1 if p[1] == "+" else -1) for p in parts if p[0] == "y")
        grab_x, grab_y = any(p[0] == "x" for p in parts), any(p[0] == "y" for p in parts)

        def land(b, rng, mode=mode, dx=dx, dy=dy, gx=grab_x, gy=grab_y):
            nx, ny = rng.normal(0.0, sigma, 2)
            return ops.drag_edges(b, mode, dx + (nx if gx else 0.0), dy + (ny if gy else 0.0))

        plans.append(_Plan(f"drag {mode}", "drag", ("drag",), 1, ops.drag_edges(box, mode, dx, dy), drag=land))
    return plans


def _plan_seconds(plan: _Plan, hand: str) -> float:
    """Expected time of a plan (for choosing; the Clock times what is done)."""
    base = BASE_SECONDS[plan.kind] * plan.presses
    return base + M + (H if DEVICE[plan.kind][0] != hand else 0.0)


def _plans(box, seen, left: int, sigma: float) -> list[_Plan]:
    offset = ops.to_box(box, seen[0], seen[1])
    yaw_err = _yaw_error(box, seen)
    return _key_plans(box, seen, offset, yaw_err, left) + _drag_plans(box, seen, offset, yaw_err, sigma)


def _choose(plans, box, seen, iou: float, hand: str, left: int, sigma: float) -> tuple[_Plan, float]:
    """The plan with the most overlap gained per second, looking one edit ahead.

    A plan is worth the better of its own gain per second and that of the plan followed by the
    best next edit (a box turned 90 degrees off first needs the turn, although the turn alone
    gains little): the person plans a couple of edits, not one.
    """
    finals, owner, seconds = [], [], []
    for i, p in enumerate(plans):
        t1 = _plan_seconds(p, hand)
        finals.append(p.final)
        owner.append(i)
        seconds.append(t1)
        for q in _plans(p.final, seen, left - p.presses, sigma):
            finals.append(q.final)
            owner.append(i)
            seconds.append(t1 + _plan_seconds(q, DEVICE[p.kind][1]))
    finals = np.array(finals)
    gains = bev_iou_paired(finals, np.broadcast_to(seen, finals.shape)) - iou
    score = np.full(len(plans), -np.inf)
    np.maximum.at(score, np.array(owner), gains / np.array(seconds))
    best = int(np.argmax(score))
    return plans[best], float(score[best])


def correct_steps(box, seen, *, target: float = DEFAULT_TARGET, profile="skilled", rng=None,
                  budget: int = DEFAULT_BUDGET, clock: Clock | None = None) -> list[Step]:
    """Edit ``box`` until its BEV IoU with ``seen`` reaches ``target`` or ``budget`` actions are spent.

    Every Step is an "update" carrying the box after it. Deterministic for a given ``rng`` state
    (a numpy Generator; only drags draw from it). ``clock`` carries the KLM state between calls.
    """
    prof = get_profile(profile)
    rng = rng if rng is not None else np.random.default_rng(0)
    clock = clock if clock is not None else Clock(prof)
    cur = np.asarray(box, dtype=np.float64).reshape(7).copy()
    seen = np.asarray(seen, dtype=np.float64).reshape(7)
    steps: list[Step] = []
    iou = bev_iou(cur, seen)
    while len(steps) < budget and iou < target:
        plans = _plans(cur, seen, budget - len(steps), prof.drag_sigma)
        if not plans:
            break
        best, score = _choose(plans, cur, seen, iou, clock.hand, budget - len(steps), prof.drag_sigma)
        if not score > 0:
            break  # no edit on offer brings the box closer
        plan = best
        if plan.kind == "key":
            for _ in range(plan.presses):
                cur = plan.press(cur)
                steps.append(Step("key", "update", cur.copy(), clock.tick("key", plan.unit), action=plan.action))
                iou = bev_iou(cur, seen)
                if iou >= target:
                    break
        else:
            cur = plan.drag(cur, rng)
            steps.append(Step("drag", "update", cur.copy(), clock.tick("drag", plan.unit), action=plan.action))
            iou = bev_iou(cur, seen)
    return steps


def draw_steps(seen, profile="skilled", rng=None, *, target: float = DEFAULT_TARGET,
               budget: int = DEFAULT_BUDGET, clock: Clock | None = None) -> list[Step]:
    """The baseline: draw the box by hand, then edit it to the target (``correct_steps``).

    The person drags a rectangle over the object's footprint as if it were axis-aligned (its
    length along x when the heading is nearer x, else along y), each corner landing with the drag
    noise; the tool makes the long side the length, yaw 0 or pi/2, and takes the height from the
    points under it (here: the seen box's z and height, BEV IoU does not look at them). The heading
    then comes from the handle, the sides from edges or keys, as ``correct_steps`` decides.
    """
    prof = get_profile(profile)
    rng = rng if rng is not None else np.random.default_rng(0)
    clock = clock if clock is not None else Clock(prof)
    s = np.asarray(seen, dtype=np.float64).reshape(7)
    yaw = float(wrap_yaw(s[6]))
    along_x = abs(np.cos(yaw)) >= abs(np.sin(yaw))
    dx, dy = (s[3], s[4]) if along_x else (s[4], s[3])
    n = rng.normal(0.0, prof.drag_sigma, 4)
    box = ops.draw_rectangle(s[0] - dx / 2 + n[0], s[1] - dy / 2 + n[1],
                             s[0] + dx / 2 + n[2], s[1] + dy / 2 + n[3], s[2], s[5])
    steps = [Step("drag", "create", box.copy(), clock.tick("drag", ("draw",), decisions=DRAW_DECISIONS),
                  action="draw")]
    if budget > 1:
        steps += correct_steps(box, s, target=target, profile=prof, rng=rng, budget=budget - 1, clock=clock)
    return steps
