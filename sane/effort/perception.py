"""What the simulated annotator believes about an object: read from its points, not from the truth.

A person boxing an object in a point cloud sees its returns, not its reference box. So the seen box
is built from the points the scanner got of it:

- **Edges the points show.** Along the box's length and across it, an end of the object is shown
  when the points reach it: their extreme lies within two point spacings of the reference's face
  (the reference only says *whether* the scanner saw that end, never where the person puts it).
  The person puts a shown edge half a spacing beyond the last return (the surface lies between it
  and the next missing one), with a reading error of ``edge_sigma + read_factor * spacing``.
- **Edges they do not.** An end the points do not reach (the far side, an occluded or end-on
  part) is placed from the shown end by the person's guess of the class's usual size: the class's
  typical size drawn with the class's own spread (``sane.oneclick.SIZE_PRIORS``: nobody knows a
  particular car's length better than cars vary), never shorter than what the points show; one
  guess per track, kept from frame to frame. Where neither end shows, the guess is centred on the
  points.
- **Heading** is read off the longest run of points the person sees: both ends of it placed with
  the reading error, ``atan(sqrt(2) * error / span)``; an object seen end-on shows only its width
  and its heading is less certain than one seen from the side.
- **Height**: the top from the highest return, the bottom on the road (the tool fits both from the
  points; the bird's-eye IoU that ends the edits does not look at them).

**Looking at an assist's box** (``reconcile``): what lies within the person's own uncertainty of
what they believe (twice its std: the reading error for a shown edge, the class's spread for a
guessed one, the heading's) they cannot tell from right, and they take it; so a one-click's far
side is kept where the person could not have known better, and edited where it is visibly off.

``spacing`` is the object's own point spacing (median distance of each return to its nearest
neighbour), so the error grows where the points are few, far or sparse, on
any scanner, with no range law tuned to one. A profile (``sane.effort.profiles``) says how well a
person reads points (``edge_sigma``, ``read_factor``), not how close they get to the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sane.boxes import wrap_yaw
from sane.effort.operations import MIN_SIDE
from sane.effort.profiles import get_profile
from sane.oneclick.params import SIZE_PRIORS

SHOWN_SPACINGS = 2.0  # an end is shown when the points reach within this many spacings of it
MIN_SPACING = 0.02  # m: returns closer than this read as one surface (a scanner's range noise)
NO_POINTS_SPACING = 1.0  # m: the spacing of an object of fewer than two returns (nothing to read)
HEADING_MIN_SPAN = 0.1  # m: a run shorter than this says nothing more about the heading
ADOPT_SIGMAS = 2.0  # a part of an assist's box this close to the belief (in its std) looks right


def point_spacing(xyz: np.ndarray) -> float:
    """Median distance of each point to its nearest neighbour (m), at least MIN_SPACING. In 3D: a
    vertical face's returns stack in the bird's-eye view, so only the scan's own steps (along a
    ring, between rings) say how far apart the surface was sampled."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    if xyz.shape[0] < 2:
        return NO_POINTS_SPACING
    dist, _ = cKDTree(xyz).query(xyz, k=2)
    return float(max(np.median(dist[:, 1]), MIN_SPACING))


def _to_box_frame(ref: np.ndarray, xy: np.ndarray) -> np.ndarray:
    c, s = np.cos(ref[6]), np.sin(ref[6])
    d = xy - ref[:2]
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


@dataclass(frozen=True)
class Belief:
    """What the person believes of an object: the box, and how sure they are of each part of it
    (std of its edges in its own frame, -length, +length, -width, +width, and of its heading)."""

    box: np.ndarray  # (7,)
    edge_sigma: np.ndarray  # (4,) m
    yaw_sigma: float  # rad


def perceive(reference_box, points, class_name: str | None = None, profile="skilled", rng=None,
             belief_rng=None) -> np.ndarray:
    """The (7,) box the annotator sees (``believe``'s box)."""
    return believe(reference_box, points, class_name, profile, rng, belief_rng).box


def believe(reference_box, points, class_name: str | None = None, profile="skilled", rng=None,
            belief_rng=None) -> Belief:
    """The (7,) box the annotator sees of the object whose reference is ``reference_box``, from
    ``points`` ((N, >=3), its returns, e.g. those inside the reference box) and its class.

    ``rng`` draws this look's reading errors; ``belief_rng`` the person's guess of the object's
    usual length and width (default: ``rng``). Pass one seeded per track so the guess stays the
    same from frame to frame: a person does not forget what size they took a car for.
    Deterministic for given rng states: always 10 normals from rng, 2 from belief_rng, in order.
    """
    prof = get_profile(profile)
    rng = rng if rng is not None else np.random.default_rng(0)
    ref = np.asarray(reference_box, dtype=np.float64).reshape(7)
    pts = np.asarray(points, dtype=np.float64)
    pts = pts.reshape(0, 3) if pts.size == 0 else pts
    z = rng.normal(0.0, 1.0, 10)
    z[4:6] = (belief_rng if belief_rng is not None else rng).normal(0.0, 1.0, 2)
    spacing = point_spacing(pts[:, :3])
    error = prof.edge_sigma + prof.read_factor * spacing
    prior = SIZE_PRIORS.get(class_name or "")
    local = _to_box_frame(ref, pts[:, :2]) if pts.shape[0] else np.zeros((0, 2))
    centre, size, spans, sigma = np.zeros(2), np.zeros(2), np.zeros(2), np.full(4, error)
    for a in (0, 1):
        half = ref[3 + a] / 2.0
        lo, hi = (float(local[:, a].min()), float(local[:, a].max())) if local.shape[0] else (0.0, 0.0)
        spans[a] = hi - lo
        reach = SHOWN_SPACINGS * spacing
        readable = local.shape[0] >= 2  # one return shows no edge
        lo_shown, hi_shown = readable and lo <= -half + reach, readable and hi >= half - reach
        lo_edge = lo - spacing / 2.0 + error * z[2 * a]
        hi_edge = hi + spacing / 2.0 + error * z[2 * a + 1]
        seen_extent = hi - lo + spacing
        if prior is not None:
            typical, spread = (prior.length, prior.width)[a], (prior.length_std, prior.width_std)[a]
            usual = typical * float(np.exp(spread * z[4 + a]))
        else:  # a class without a usual size: only what the points show
            typical, spread, usual = seen_extent, 0.0, seen_extent
        guess = max(usual, seen_extent)
        unsure = float(np.hypot(error, typical * spread))  # an edge placed by the guess
        if lo_shown and hi_shown:
            pass
        elif lo_shown:
            hi_edge = lo_edge + guess
            sigma[2 * a + 1] = unsure
        elif hi_shown:
            lo_edge = hi_edge - guess
            sigma[2 * a] = unsure
        else:
            mid = (lo + hi) / 2.0 + error * z[2 * a]
            lo_edge, hi_edge = mid - guess / 2.0, mid + guess / 2.0
            sigma[2 * a:2 * a + 2] = float(np.hypot(error, typical * spread / 2.0))
        centre[a] = (lo_edge + hi_edge) / 2.0
        size[a] = max(MIN_SIDE, hi_edge - lo_edge)
    span = max(float(spans.max()), HEADING_MIN_SPAN)
    yaw_sigma = float(np.arctan(np.sqrt(2.0) * error / span))
    c, s = np.cos(ref[6]), np.sin(ref[6])
    seen = ref.copy()
    seen[0] = ref[0] + c * centre[0] - s * centre[1]
    seen[1] = ref[1] + s * centre[0] + c * centre[1]
    seen[3], seen[4] = size
    seen[6] = float(wrap_yaw(ref[6] + yaw_sigma * z[6]))
    bottom = ref[2] - ref[5] / 2.0
    top = float(pts[:, 2].max()) + spacing / 2.0 if pts.shape[0] else ref[2] + ref[5] / 2.0
    top += error * z[7]
    bottom += prof.edge_sigma * z[8]
    seen[5] = max(MIN_SIDE, top - bottom)
    seen[2] = (top + bottom) / 2.0
    return Belief(seen, sigma, yaw_sigma)


def reconcile(belief: Belief, box) -> np.ndarray:
    """The seen box once the person has looked at ``box`` (an assist's): where a part of it lies
    within ``ADOPT_SIGMAS`` of what they believe, they cannot tell it is wrong and take it as it is
    (its heading, then each edge); the rest stays what they believe. A box turned visibly off
    changes nothing. The same for every assist: only the person's own uncertainty decides."""
    seen = np.asarray(belief.box, dtype=np.float64).reshape(7).copy()
    b = np.asarray(box, dtype=np.float64).reshape(7)
    turn = float(np.mod(b[6] - seen[6] + np.pi / 2.0, np.pi) - np.pi / 2.0)  # the front does not show
    if abs(turn) > ADOPT_SIGMAS * belief.yaw_sigma:
        return seen
    yaw = float(wrap_yaw(seen[6] + turn))
    c, s = np.cos(yaw), np.sin(yaw)
    d = b[:2] - seen[:2]
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    # the box's extent along the axes it shares with the seen box (turned by a multiple of pi/2 or not)
    along = abs(np.cos(b[6] - yaw)) >= abs(np.sin(b[6] - yaw))
    box_size = np.array([b[3], b[4]]) if along else np.array([b[4], b[3]])
    edges = np.array([-seen[3] / 2.0, seen[3] / 2.0, -seen[4] / 2.0, seen[4] / 2.0])
    theirs = np.array([local[0] - box_size[0] / 2.0, local[0] + box_size[0] / 2.0,
                       local[1] - box_size[1] / 2.0, local[1] + box_size[1] / 2.0])
    take = np.abs(theirs - edges) <= ADOPT_SIGMAS * belief.edge_sigma
    edges = np.where(take, theirs, edges)
    centre = np.array([(edges[0] + edges[1]) / 2.0, (edges[2] + edges[3]) / 2.0])
    seen[0] += c * centre[0] - s * centre[1]
    seen[1] += s * centre[0] + c * centre[1]
    seen[3] = max(MIN_SIDE, edges[1] - edges[0])
    seen[4] = max(MIN_SIDE, edges[3] - edges[2])
    seen[6] = yaw
    return seen


def belief_rng(seed_key, track: int, m: int) -> np.random.Generator:
    """The rng of the person's size guess for an object: one per track of the scene (seed_key is
    (seed, stream, scene, frame)), per object where it has no track."""
    seed, _, scene = seed_key[:3]
    return np.random.default_rng([seed, 2, scene, track] if track >= 0 else [*seed_key, m, 2])
