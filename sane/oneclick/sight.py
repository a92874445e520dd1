"""Growing a partly seen box toward its class's size, checked along the scanner's lines of sight.

A scanner sees one or two sides of an object, so the fitted rectangle is often too short or too
narrow. Each side the rectangle has to grow is checked along the lines of sight: the box may grow
into space the scanner could not see (behind the object itself, or behind something nearer), and
stops where the beams went through (a fully seen short car is not stretched). The far side grows
first, so the seen side stays where it was observed.

A vehicle's near face (the side the sensor lies beyond, reached by its low body: the beams
stopped there) never moves toward the sensor, neither while growing nor when a box below the
class's smallest size is floored: the unseen part lies behind what was seen. A vehicle seen
end-on (its near face, no side along that axis) hides what lies behind that face, so there the
growth stops only where most samples across it see through: single beams pass a narrow
fragment's edge, a rounded flank, a window (``OneClickParams.shadow_free_share``).
"""

from __future__ import annotations

import numpy as np

from sane.ground import GroundModel
from sane.oneclick.context import FREE, UNKNOWN, RangeImage
from sane.oneclick.lshape import RectFit
from sane.oneclick.params import OneClickParams, SizePrior


def seen_face(rect: RectFit, k: int, xy: np.ndarray, params: OneClickParams):
    """(lateral position, seen length) of the side parallel to axis ``k`` that faces the sensor,
    when the points show that side along most of the rectangle (then the object's extent along
    ``k`` is where that side ends); None when that side was not seen."""
    m = 1 - k
    proj = xy @ rect.axes.T  # (n, 2) in the rectangle's axes; the sensor (origin) projects to 0
    near_edge = rect.lo[m] if 0.0 < (rect.lo[m] + rect.hi[m]) / 2.0 else rect.hi[m]
    on = np.abs(proj[:, m] - near_edge) <= params.face_tol
    extent = rect.hi[k] - rect.lo[k]
    if on.sum() < params.face_min_points or extent <= 0:
        return None
    along = np.sort(proj[on, k])
    covered = along[-1] - along[0]
    biggest_gap = float(np.diff(along).max()) if along.size > 1 else extent
    if covered >= params.face_cover * extent and biggest_gap <= 0.5 * extent:
        return float(near_edge), float(covered)
    return None


def near_face(rect: RectFit, k: int, xy: np.ndarray, params: OneClickParams) -> int:
    """The side of axis ``k`` (+1: ``hi``, -1: ``lo``) that the scanner saw as the object's near
    face, or 0. The sensor lies beyond that side, and the object's low body (``xy``: the side
    panels, below the windows) reaches it: the beams stopped there, so the object lies behind it
    and never in front of it. A side reached only by high points (a car seen over a nearer one)
    is no face: the object may go on toward the sensor under the occluder's shadow."""
    if 0.0 < rect.lo[k]:
        sign, edge = -1, rect.lo[k]
    elif 0.0 > rect.hi[k]:
        sign, edge = 1, rect.hi[k]
    else:
        return 0  # the sensor looks at that axis from the side: both ends may be hidden
    if xy.shape[0] == 0:
        return 0
    d = np.abs(xy @ rect.axes[k] - edge)
    on = int(np.count_nonzero(d <= params.near_face_tol))
    return sign if on >= max(params.near_face_min_points, params.near_face_share * xy.shape[0]) else 0


def side_spread(rect: RectFit, k: int, near_other: int, xy: np.ndarray, params: OneClickParams) -> float:
    """How far (m) along axis ``k`` the low body shows the near side parallel to ``k`` (the
    side of the other axis named by ``near_other``, see ``near_face``); 0 when there is none."""
    if near_other == 0 or xy.shape[0] == 0:
        return 0.0
    m = 1 - k
    edge = rect.hi[m] if near_other > 0 else rect.lo[m]
    proj = xy @ rect.axes.T
    on = np.abs(proj[:, m] - edge) <= params.near_face_tol
    if np.count_nonzero(on) < 2:
        return 0.0
    lo, hi = np.percentile(proj[on, k], [5, 95])
    return float(hi - lo)


def side_allowance(rect: RectFit, k: int, sign: int, need: float, ground: GroundModel,
                   visibility: RangeImage | None, heights: tuple[float, ...], params: OneClickParams,
                   face: float | None = None, share: float = 0.0) -> float:
    """How far (m, <= need) side ``sign`` of axis ``k`` may move out before the scanner saw
    through the space it would take. ``face``: the lateral position of a seen side along ``k``,
    whose continuation (just outside it) is then probed too: a seen side ends where it ends.
    ``share``: the growth stops where more than this share of the samples across the side see
    through (0: any one of them); the probe outside a seen side counts alone."""
    if need <= 0:
        return 0.0
    if visibility is None:
        return need
    axes = rect.axes
    m = 1 - k
    steps = np.arange(1, int(np.ceil(need / params.sight_step)) + 1) * params.sight_step
    steps = np.minimum(steps, need)
    edge = rect.hi[k] if sign > 0 else rect.lo[k]
    along = edge + sign * steps  # (S,)
    lateral = rect.lo[m] + np.array(params.sight_lateral) * (rect.hi[m] - rect.lo[m])
    if face is not None:
        outward = -1.0 if face <= (rect.lo[m] + rect.hi[m]) / 2.0 else 1.0
        lateral = np.append(lateral, face + outward * params.face_probe)
    coord = np.zeros((steps.size, lateral.size, 2))
    coord[..., k] = along[:, None]
    coord[..., m] = lateral[None, :]
    xy = coord.reshape(-1, 2) @ axes  # back to x, y
    g = ground.height_at(xy)
    rng = np.hypot(xy[:, 0], xy[:, 1])
    free = np.ones(xy.shape[0], dtype=bool)
    for h in heights:  # seen through at both heights: nothing there (one alone may be a gap
        # under a sill or between legs)
        state = visibility.visibility(np.column_stack([xy, g + h]))
        # no return at all: near by, a dark (absorbing) surface, so possibly our object; but a
        # beam that would only meet the road far away returns nothing anyway: no evidence there,
        # and the box must not grow on no evidence
        drop = np.maximum(-g - h, 1e-3)  # the beam's height above the road at the sample
        road_hit = rng * np.maximum(-g, 1e-3) / drop
        free &= (state == FREE) | ((state == UNKNOWN) & (road_hit > params.dark_range))
    free = free.reshape(steps.size, lateral.size)
    n_in = len(params.sight_lateral)
    blocked = free[:, :n_in].mean(axis=1) > share  # a beam went through: nothing there
    if lateral.size > n_in:
        blocked |= free[:, n_in:].any(axis=1)
    if not blocked.any():
        return need
    first = int(np.argmax(blocked))
    return float(steps[first - 1]) if first > 0 else 0.0


class Allowance:
    """``side_allowance`` of one rectangle, computed once per side for the largest growth any
    candidate class asks (a shorter growth is allowed up to the same first blocked step).
    ``solid``: the object is a vehicle, whose near faces (``near_face``) stay where seen."""

    def __init__(self, rect: RectFit, ground: GroundModel, visibility: RangeImage | None,
                 obj_height: float, max_need: float, xy: np.ndarray, params: OneClickParams,
                 solid: bool = True):
        self.rect, self.ground, self.visibility, self.params = rect, ground, visibility, params
        self.heights = tuple(min(h, 0.6 * obj_height) for h in params.sight_heights)
        self.max_need = max_need
        self.faces = [seen_face(rect, k, xy, params) for k in (0, 1)]
        # a solid body (a vehicle) hides what lies behind its near face; people and bicycles do not
        self.near = [near_face(rect, k, xy, params) if solid else 0 for k in (0, 1)]
        # an axis seen end-on only: its near face is seen, no side along it
        self.end_on = [self.near[k] != 0 and side_spread(rect, k, self.near[1 - k], xy, params)
                       < params.shadow_side_max for k in (0, 1)]
        self.cache: dict = {}

    def __call__(self, k: int, sign: int, need: float, floor: float) -> float:
        # a seen side ends the object only when it is as long as the class's smallest member:
        # a shorter one may be a fragment, or a side seen at a grazing angle
        face = self.faces[k]
        face = face[0] if face is not None and face[1] >= self.params.face_min_share * floor else None
        key = (k, sign, face is not None)
        # behind a seen near face the scanner could not look, but past its flanks and through its
        # windows: there a few beams seen through are no evidence, most of them are
        share = self.params.shadow_free_share if self.near[k] == -sign and self.end_on[k] else 0.0
        if key not in self.cache:
            self.cache[key] = side_allowance(self.rect, k, sign, self.max_need, self.ground,
                                             self.visibility, self.heights, self.params, face, share)
        return min(need, self.cache[key])


def grow_to_prior(rect: RectFit, length_axis: int, prior: SizePrior, allowance: Allowance):
    """Rectangle bounds after growing toward the prior, far side first.

    Returns (lo, hi, grown per axis, reach_lo, reach_hi): ``reach`` is how far each side could
    go on its own, the space the object may hide in (where its unseen pieces would lie)."""
    lo, hi = rect.lo.copy(), rect.hi.copy()
    reach_lo, reach_hi = rect.lo.copy(), rect.hi.copy()
    axes = rect.axes
    grown = [0.0, 0.0]
    for k in (0, 1):
        target = prior.length if k == length_axis else prior.width
        floor = prior.min_length if k == length_axis else prior.min_width
        need = target - (hi[k] - lo[k])
        if need <= 0:
            continue
        allow = {sign: allowance(k, sign, need, floor) for sign in (1, -1)}
        reach_hi[k] += allow[1]
        reach_lo[k] -= allow[-1]
        # which end lies farther from the sensor: grow that one first
        mid_other = (lo[1 - k] + hi[1 - k]) / 2.0
        ends = {}
        for sign in (1, -1):
            p = np.zeros(2)
            p[k] = hi[k] if sign > 0 else lo[k]
            p[1 - k] = mid_other
            ends[sign] = float(np.linalg.norm(p @ axes))
        far = 1 if ends[1] >= ends[-1] else -1
        for sign in (far, -far):
            if sign == allowance.near[k]:
                continue  # the seen near face stays where it was seen: nothing grows toward the sensor
            step = min(need, allow[sign])
            if sign > 0:
                hi[k] += step
            else:
                lo[k] -= step
            need -= step
            grown[k] += step
    return lo, hi, grown, reach_lo, reach_hi


def floor_to_min(lo, hi, length_axis: int, prior: SizePrior, near=(0, 0)):
    """Grow what is still below the class's smallest size: evenly on both sides, or away from
    the sensor only where ``near[k]`` names the side seen as the near face (see ``near_face``)."""
    lo, hi = lo.copy(), hi.copy()
    for k in (0, 1):
        floor = prior.min_length if k == length_axis else prior.min_width
        short = floor - (hi[k] - lo[k])
        if short > 0:
            if near[k] < 0:
                hi[k] += short
            elif near[k] > 0:
                lo[k] -= short
            else:
                lo[k] -= short / 2.0
                hi[k] += short / 2.0
    return lo, hi
