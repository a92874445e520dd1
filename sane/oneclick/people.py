"""Telling people apart who stand or walk close together, by the height profile of the group.

Seen along the line through a group, each person is a narrow peak (the head, 1.0-2.0 m up) between
lower flanks (the shoulders), and between two people the profile drops (a neck, a shoulder, or the
gap with no points at all). A bicycle with its rider has one peak (the rider's head) with the
handlebar and the wheels below it; a car's roof is a long plateau, not a narrow peak. So: project
the cluster on its long axis, take the top height per 10 cm bin, and cut at the deepest dip between
two narrow peaks that stand tall enough to be heads; repeat on the clicked side (three or more
people). The cut keeps the side the click lies on.
"""

from __future__ import annotations

import numpy as np

PROFILE_BIN = 0.1  # metres per profile bin along the group's long axis
HEAD_MIN_HEIGHT = 1.2  # metres above the ground a head peak must reach (a child; a far car's body is lower)
MAX_GROUP_WIDTH = 0.8  # metres across the group's line: one person deep (a car is wider)
HEAD_MAX_WIDTH = 0.7  # metres: the part of a peak within PEAK_BAND of its top is this narrow at most
PEAK_BAND = 0.15  # metres below a peak's top that still count as the peak (head and hair)
MIN_DIP = 0.2  # metres the profile must drop between two heads (below the lower one) ...
MIN_DIP_PER_METRE = 0.02  # ... and more far away: three scan-line spacings (0.4 deg apart), since a
# dark or glossy surface that a ring or two missed leaves a false dip of that depth
MIN_SEPARATION = 0.4  # metres between two heads' tops (two shoulders, at least)
MAX_CUTS = 3  # four people in a row at most
MAX_RANGE = 35.0  # metres: farther, a head is one scan line and a dip between heads is not seen


def profile_cut(xy: np.ndarray, hag: np.ndarray, click_xy: np.ndarray) -> np.ndarray | None:
    """Mask of the points on the click's side of the deepest dip between two head peaks, or None
    when the profile shows one person (or something that is no group of people)."""
    if xy.shape[0] < 6:
        return None
    centre = xy.mean(axis=0)
    if float(np.hypot(*centre)) > MAX_RANGE:
        return None
    q = xy - centre
    w, v = np.linalg.eigh(q.T @ q)
    axis = v[:, int(np.argmax(w))]
    t = q @ axis
    minor = np.array([-axis[1], axis[0]])
    if np.ptp(q @ minor) > MAX_GROUP_WIDTH:
        return None
    t0 = float(t.min())
    n_bins = int(np.floor((t.max() - t0) / PROFILE_BIN)) + 1
    if n_bins * PROFILE_BIN < 2 * MIN_SEPARATION:
        return None
    k = np.minimum(((t - t0) / PROFILE_BIN).astype(np.int64), n_bins - 1)
    prof = np.full(n_bins, -np.inf)
    np.maximum.at(prof, k, hag)
    # bins with no point are left out: touching people leave no gap (a gap the growing did not
    # bridge has parted them already), and a sparse far car's scan columns leave many
    filled = np.isfinite(prof)
    prof, pos = prof[filled], np.flatnonzero(filled)
    n_bins = prof.size
    # peaks: bins at least as high as both neighbours, tall enough for a head, narrow at the top
    padded = np.r_[-np.inf, prof, -np.inf]
    is_peak = (prof >= padded[:-2]) & (prof >= padded[2:]) & (prof >= HEAD_MIN_HEIGHT)
    peaks = []
    for i in np.flatnonzero(is_peak):
        if peaks and i - peaks[-1] <= 1 and prof[i] == prof[peaks[-1]]:
            continue  # a plateau's first bin stands for it
        high = prof >= prof[i] - PEAK_BAND
        lo = i
        while lo > 0 and high[lo - 1]:
            lo -= 1
        hi = i
        while hi < n_bins - 1 and high[hi + 1]:
            hi += 1
        if (pos[hi] - pos[lo] + 1) * PROFILE_BIN <= HEAD_MAX_WIDTH:
            peaks.append(int(i))
    if len(peaks) < 2:
        return None
    best, best_depth = None, max(MIN_DIP, MIN_DIP_PER_METRE * float(np.hypot(*centre)))
    for a, b in zip(peaks[:-1], peaks[1:]):  # neighbouring heads: the dip between them
        if (pos[b] - pos[a]) * PROFILE_BIN < MIN_SEPARATION:
            continue
        seg = prof[a:b + 1]
        j = int(np.argmin(seg))
        depth = min(prof[a], prof[b]) - seg[j]
        if depth >= best_depth:
            best, best_depth = a + j, depth
    if best is None:
        return None
    cut = t0 + (pos[best] + 0.5) * PROFILE_BIN
    side = float((np.asarray(click_xy, dtype=np.float64)[:2] - centre) @ axis) >= cut
    return (t >= cut) == side


def split_people_profile(xy: np.ndarray, hag: np.ndarray, click_xy) -> np.ndarray:
    """Mask of the clicked person among (n, 2) points with heights above ground ``hag``: every
    point when the profile shows no group."""
    keep = np.ones(xy.shape[0], dtype=bool)
    for _ in range(MAX_CUTS):
        idx = np.flatnonzero(keep)
        mask = profile_cut(xy[idx], hag[idx], click_xy)
        if mask is None or not mask.any() or mask.all():
            break
        keep[idx[~mask]] = False
    return keep


PERSON_MAX_TOP = 2.1  # metres: above this a person-sized cluster holds something that is no person
POLE_BAND = 0.4  # metres above PERSON_MAX_TOP where a pole's column is looked for (signs hang higher)
POLE_MAX_SPREAD = 0.35  # metres: the column is this narrow in bird's-eye view
POLE_RADIUS = 0.2  # metres around the column's axis that belong to the pole
POLE_CLUSTER_MAX = 2.5  # metres: only clusters this small (a person or a cyclist and a pole) are checked


def pole_mask(xyz: np.ndarray, hag: np.ndarray) -> np.ndarray | None:
    """Mask of the points that are not a pole (and the sign on it) standing in a person-sized
    cluster: a narrow column reaching above any person's head. None when there is no such pole,
    or when nothing person-like would be left."""
    if xyz.shape[0] < 8 or np.ptp(xyz[:, :2], axis=0).max() > POLE_CLUSTER_MAX:
        return None
    band = (hag > PERSON_MAX_TOP) & (hag <= PERSON_MAX_TOP + POLE_BAND)
    if np.count_nonzero(band) < 3 or np.ptp(xyz[band, :2], axis=0).max() > POLE_MAX_SPREAD:
        return None
    axis = xyz[band, :2].mean(axis=0)
    pole = (np.hypot(*(xyz[:, :2] - axis).T) <= POLE_RADIUS) | (hag > PERSON_MAX_TOP)
    rest = ~pole
    if np.count_nonzero(rest) < 5 or hag[rest].max() < 1.0:
        return None
    return rest
