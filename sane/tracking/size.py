"""One size per track: a rigid object's length, width and height from its best-seen frames.

A box fitted on a far or half-hidden view of a car comes out short; the same car seen near, from
its side, shows its true length. A rigid object has one size, so the track takes it from the
frames that saw it best (the most points inside, then the nearest) and gives it to every box.

Pure functions over arrays: ``track_size`` picks the size, ``apply_track_size`` gives it to
boxes, ``box_point_counts`` counts the points of one frame inside boxes (to rank the frames).
"""

from __future__ import annotations

import numpy as np

from sane.boxes import as_boxes, points_in_boxes
from sane.errors import InputError

BEST_FRAMES = 3  # the size is the median over this many best-seen frames
BEST_SHARE = 0.5  # ... that hold at least this share of the best frame's points


def best_seen_order(counts, ranges) -> np.ndarray:
    """Indices of the frames, best seen first: the most points, ties (within 10 %) to the nearest.

    counts: (T,) points inside the box per frame, or None (all equal: the nearest wins);
    ranges: (T,) distance of the box from the sensor.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    if counts is None:
        return np.argsort(r, kind="stable")
    c = np.asarray(counts, dtype=np.float64).reshape(-1)
    if c.shape != r.shape:
        raise InputError(f"counts have {c.size} values for {r.size} boxes")
    # counts in bands of 10 % of the best count: within a band, the nearer frame ranks first
    top = max(float(c.max()), 1.0)
    band = np.floor((top - c) / (0.1 * top))
    return np.lexsort((r, band))


def track_size(boxes, counts=None, ranges=None, best: int = BEST_FRAMES) -> np.ndarray:
    """(3,) l, w, h of a rigid track from its (T, 7) boxes (each in its own LiDAR frame).

    counts: (T,) points inside each box in its frame (``box_point_counts``), None when unknown;
    ranges: (T,) distances from the sensor, default the boxes' bird's-eye range from the LiDAR
    origin. The size is the per-dimension median over the ``best`` best-seen boxes
    (``best_seen_order``) that hold at least ``BEST_SHARE`` of the best one's points.
    """
    b = as_boxes(boxes)
    if b.shape[0] == 0:
        raise InputError("a track needs at least one box to have a size")
    r = np.hypot(b[:, 0], b[:, 1]) if ranges is None else np.asarray(ranges, dtype=np.float64).reshape(-1)
    if r.shape[0] != b.shape[0]:
        raise InputError(f"ranges have {r.shape[0]} values for {b.shape[0]} boxes")
    order = best_seen_order(counts, r)
    pick = order[: max(int(best), 1)]
    if counts is not None:  # a much worse view never averages in (half the best count at least)
        c = np.asarray(counts, dtype=np.float64).reshape(-1)
        pick = pick[c[pick] >= BEST_SHARE * c[order[0]]]
    return np.median(b[pick, 3:6], axis=0)


def apply_track_size(boxes, size, anchor: str = "bottom") -> np.ndarray:
    """(T, 7) boxes with their l, w, h replaced by ``size`` (3,) or per-box sizes (T, 3).

    anchor: "bottom" keeps each box's bottom on its ground (z moves by half the height change),
    "centre" keeps the centre. The footprint stays centred on the box's centre.
    """
    b = as_boxes(boxes)
    s = np.asarray(size, dtype=np.float64)
    try:
        s = np.broadcast_to(s, (b.shape[0], 3))
    except ValueError:
        raise InputError(f"size must have 3 values or shape ({b.shape[0]}, 3), got {s.shape}") from None
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError("a track's size must be positive and finite")
    if anchor not in ("bottom", "centre"):
        raise InputError(f"anchor must be 'bottom' or 'centre', got {anchor!r}")
    out = b.copy()
    if anchor == "bottom":
        out[:, 2] += (s[:, 2] - b[:, 5]) / 2.0
    out[:, 3:6] = s
    return out


def box_point_counts(points, boxes) -> np.ndarray:
    """(M,) number of the frame's ``points`` (N, >=3) inside each of its (M, 7) boxes."""
    b = as_boxes(boxes)
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] < 3:
        raise InputError(f"points must have shape (N, >=3), got {p.shape}")
    if b.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return points_in_boxes(p[:, :3], b).sum(axis=0).astype(np.int64)
