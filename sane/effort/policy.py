"""The simulated annotator's policy: see the object, take the first assist on offer, correct it.

Driver-agnostic: the policy decides and produces ``Step``s; the caller supplies the assists'
results through callables (the offline benchmark from the engine, the simulated workers from the
platform's HTTP API), so both drivers run literally this code.

Per object (``annotate_object``):

1. The annotator sees the object as its points show it (``sane.effort.perception.perceive``) and
   finds it in the frame: one fixation where the tool shows it (a carried box, a proposal on it),
   else a visual search over the frame's objects (``search``; ``sane.effort.costs``).
2. With ``auto``, a box an accepted whole track put on the frame is kept as it is (``track_fn``:
   no action, selected only for an edit), and an object without a box on the previous frame takes
   the undecided track on it (``track_offer`` at BEV IoU >= ``TRACK_ACCEPT_IOU``, one action for all
   the track's frames). Otherwise
   they take the first assist their configuration offers (``choose_assist``), in this order:
   - ``carry``: the object had a box on the previous frame, so the frame change already brought
     it here (every configuration carries: ``copy`` in baseline and oneclick, the motion model in
     motion, guided tracking in guided and full; the tool hides proposals under a box, so a
     carried object never reaches the proposal step);
   - ``proposal``: a proposal overlaps what they see by BEV IoU >= ``PROPOSAL_ACCEPT_IOU`` (the
     usual detection-match rule, the proposals benchmark's ``object_recall_50``);
   - ``image_click`` (opt-in, where the driver offers it: the oneclick feature and a camera that
     sees the object): a click in the image where the object shows, one click like a one-click;
     a failed one is followed by the point-cloud click;
   - ``oneclick``: there is a point to click (the protocol's simulated click, holding C);
   - ``draw``: by hand (``draw_steps``).
   An assist that gives no box (a failed one-click, a carry the driver could not make) costs its
   action and the next one is taken.
3. A class key when the box's class is not the object's (drawn boxes take the tool's last class,
   one-click and proposals their guess, carried boxes keep theirs).
4. A look at the box in each view it needs (``check_seconds``), then edits until the BEV IoU
   with the seen box reaches the target or the budget runs out (``correct_steps``).

Finding and checking cost time, not actions: ``ObjectTrace.looking``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sane.effort.correct import DEFAULT_BUDGET, DEFAULT_TARGET, correct_steps, draw_steps
from sane.effort.costs import Clock, check_seconds, search_seconds
from sane.effort.perception import Belief, perceive, reconcile
from sane.effort.profiles import get_profile
from sane.effort.steps import ObjectTrace, Step
from sane.iou import bev_iou, bev_iou_matrix

__all__ = [
    "ASSISTS", "DEFAULT_BUDGET", "DEFAULT_TARGET", "PROPOSAL_ACCEPT_IOU", "ObjectTrace", "Step",
    "annotate_object", "best_proposal", "choose_assist", "correct_steps", "draw_steps", "perceive",
]

ASSISTS = ("carry", "track", "proposal", "oneclick", "draw")  # and "image_click" where a driver offers it
PROPOSAL_ACCEPT_IOU = 0.5
# A whole track is taken where it is on the object, the QA's same-object rule (sane.qa.QAParams.match_iou):
# one accept gives every frame's box, so a box to fix on this frame is still worth taking.
TRACK_ACCEPT_IOU = 0.3


def best_proposal(seen, proposals) -> tuple[int | None, float]:
    """Index and BEV IoU of the proposal overlapping ``seen`` most (None, 0.0 when there is none)."""
    props = np.asarray(proposals if proposals is not None else np.zeros((0, 7)), dtype=np.float64).reshape(-1, 7)
    if not len(props):
        return None, 0.0
    ious = bev_iou_matrix(np.asarray(seen, dtype=np.float64).reshape(1, 7), props)[0]
    k = int(np.argmax(ious))
    return (k, float(ious[k])) if ious[k] > 0 else (None, 0.0)


def choose_assist(features, *, has_previous: bool, proposal_box=None, proposals_iou: float = 0.0,
                  can_click: bool = False, min_proposal_iou: float = PROPOSAL_ACCEPT_IOU,
                  can_image_click: bool = False) -> str:
    """The first assist ``features`` offer for this object: carry, proposal, image_click (only
    with ``can_image_click``), oneclick or draw."""
    feats = set(features)
    if has_previous:
        return "carry"
    if "proposals" in feats and proposal_box is not None and proposals_iou >= min_proposal_iou:
        return "proposal"
    if "oneclick" in feats and can_image_click:
        return "image_click"
    if "oneclick" in feats and can_click:
        return "oneclick"
    return "draw"


def _as_result(value):
    """(box or None, class or None) from what a one-click or carry callable returned."""
    if value is None:
        return None, None
    if hasattr(value, "ok") and hasattr(value, "box"):  # sane.oneclick.OneClickResult
        return (value.box, getattr(value, "class_name", None)) if value.ok else (None, None)
    if isinstance(value, dict):
        return value.get("box") if value.get("ok", True) else None, value.get("class_name")
    if isinstance(value, tuple):
        return value[0], (value[1] if len(value) > 1 else None)
    return value, None


def annotate_object(features, seen, *, cls: str | None = None, previous_box=None, proposals=None,
                    proposal_classes=None, click=None,
                    oneclick_fn: Callable | None = None, carry_fn: Callable | None = None,
                    profile="skilled", rng=None, target: float = DEFAULT_TARGET,
                    budget: int = DEFAULT_BUDGET, last_class: str | None = None,
                    clock: Clock | None = None, image_click_fn: Callable | None = None,
                    search: tuple[int, int] | None = None, track_fn: Callable | None = None,
                    track_offer: tuple | None = None) -> ObjectTrace:
    """Annotate one object end to end (see the module docstring); returns its ObjectTrace.

    seen: what the annotator believes (``sane.effort.perception.believe``: a Belief, whose box they
    set out to match and which an assist's box may settle, ``reconcile``), or a plain (7,) box they
    are sure of; cls: its class. previous_box: the track's
    box on the previous frame, or None. carry_fn(): the box the tracker carried here (box, or
    (box, class)); without it the carry is a copy of previous_box. proposals: (K, 7) proposals
    shown on the frame, proposal_classes their classes. click: (3,) where the person clicks, or
    None; oneclick_fn(click) -> box | (box, class) | OneClickResult | {"ok", "box", "class_name"}
    | None. last_class: the tool's last used class (drawn boxes get it). clock: KLM state to keep
    across objects (one is made per object otherwise). image_click_fn(): the box of the person's
    click in a camera image where the object shows ({"ok", "box", "class_name", "click"}: click is
    the 3D point the ray found, or one of oneclick_fn's forms); None: no camera sees the object.
    search: (items, targets): the frame's objects and how many of them, this one included, have no
    box yet, for the visual search that finds it where the tool does not show it; None: finding it
    is not timed. track_fn(): the box an accepted whole track (the ``auto`` tool) already put here
    (box, or (box, class)); it is kept as it is, selected only when it needs an edit. track_offer:
    (box, class, BEV IoU with what is seen) of the undecided track on the object, accepted on all
    its frames with one action where the IoU reaches ``TRACK_ACCEPT_IOU``.
    """
    prof = get_profile(profile)
    rng = rng if rng is not None else np.random.default_rng(0)
    clock = clock if clock is not None else Clock(prof)
    clock.new_object()
    belief = seen if isinstance(seen, Belief) else None
    seen = np.asarray(belief.box if belief is not None else seen, dtype=np.float64).reshape(7)
    steps: list[Step] = []
    failed: list[str] = []
    has_previous = previous_box is not None
    p_index, p_iou = (None, 0.0)
    if "proposals" in set(features) and proposals is not None:
        proposals = np.asarray(proposals, dtype=np.float64).reshape(-1, 7)
        p_index, p_iou = best_proposal(seen, proposals)
    can_click = click is not None and oneclick_fn is not None
    can_image = image_click_fn is not None
    present = _as_result(track_fn()) if track_fn is not None else (None, None)
    offered = ("tracks" in set(features) and not has_previous and track_offer is not None
               and track_offer[0] is not None and track_offer[2] >= TRACK_ACCEPT_IOU)
    shown = (has_previous or present[0] is not None or offered
             or ("proposals" in set(features) and p_index is not None and p_iou >= PROPOSAL_ACCEPT_IOU))
    looking = 0.0 if search is None else search_seconds(search[0], search[1], shown, prof)
    box, box_cls, assist = None, None, "draw"
    if present[0] is not None:  # an accepted track's box: already here, nothing to do to have it
        box, box_cls, assist = np.asarray(present[0], dtype=np.float64), present[1] or cls, "track"
    elif offered:  # highlight the track's box and accept it: boxes on all its frames
        box, box_cls, assist = np.asarray(track_offer[0], dtype=np.float64), track_offer[1] or last_class, "track"
        steps.append(Step("accept", "accept_track", box.copy(), clock.tick("accept", ("accept",)),
                          action="accept_track"))
    while box is None:
        assist = choose_assist(features, has_previous=has_previous,
                               proposal_box=None if p_index is None else proposals[p_index],
                               proposals_iou=p_iou, can_click=can_click, can_image_click=can_image)
        if assist == "carry":
            has_previous = False
            if carry_fn is None:
                box, box_cls = np.asarray(previous_box, dtype=np.float64), cls
            else:
                box, box_cls = _as_result(carry_fn())
                box_cls = box_cls or cls  # a carried box keeps its track's class
            if box is not None:
                steps.append(Step("carry", "carry", np.asarray(box, dtype=np.float64).copy(),
                                  clock.tick("carry", ("carry",)), action="carry"))
            else:
                failed.append("carry")
        elif assist == "proposal":
            box = np.asarray(proposals[p_index], dtype=np.float64)
            box_cls = proposal_classes[p_index] if proposal_classes is not None else None
            box_cls = box_cls or last_class
            steps.append(Step("accept", "accept", box.copy(), clock.tick("accept", ("accept",)),
                              action="accept", proposal_index=int(p_index)))
        elif assist == "image_click":
            can_image = False
            value = image_click_fn()
            box, box_cls = _as_result(value)
            box_cls = box_cls or last_class
            seed = value.get("click") if isinstance(value, dict) else None
            steps.append(Step("click", "oneclick", None if box is None else np.asarray(box, dtype=np.float64).copy(),
                              clock.tick("click", ("click",)), action="image_click",
                              click=None if seed is None else np.asarray(seed, dtype=np.float64)))
            if box is None:
                failed.append("image_click")
        elif assist == "oneclick":
            can_click = False
            point = np.asarray(click, dtype=np.float64).reshape(3)
            box, box_cls = _as_result(oneclick_fn(point))
            box_cls = box_cls or last_class
            steps.append(Step("click", "oneclick", None if box is None else np.asarray(box, dtype=np.float64).copy(),
                              clock.tick("click", ("click",)), action="oneclick", click=point))
            if box is None:
                failed.append("oneclick")
        else:
            steps += draw_steps(seen, prof, rng, target=target, budget=max(1, budget - len(steps)), clock=clock)
            box, box_cls = steps[-1].box, last_class
    box = np.asarray(box, dtype=np.float64).reshape(7).copy()
    looking += check_seconds("draw" if assist == "draw" else "assist", prof)
    if belief is not None and assist != "draw":  # looking the assist's box over settles what it can
        seen = reconcile(belief, box)
    if present[0] is not None and budget > 0 and (bev_iou(box, seen) < target or (cls is not None and box_cls != cls)):
        steps.append(Step("key", "select", box.copy(), clock.tick("key", ("select",)), action="select"))
    if cls is not None and box_cls != cls and len(steps) < budget:
        steps.append(Step("class", "class", box.copy(), clock.tick("class", ("class",)),
                          action="class", class_name=cls))
        box_cls = cls
    if assist != "draw" or bev_iou(box, seen) < target:
        steps += correct_steps(box, seen, target=target, profile=prof, rng=rng,
                               budget=budget - len(steps), clock=clock)
    if steps and steps[-1].box is not None:
        box = steps[-1].box.copy()
    iou = bev_iou(box, seen)
    return ObjectTrace(steps, box, assist, bool(iou >= target), box_cls, float(iou), failed, looking)
