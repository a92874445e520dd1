"""The ``auto`` tool's whole-track pre-labels as the simulated annotator meets them, one scene at a time.

The tool (static/annotate/track_proposals.js) shows each undecided track's box on the frames it
spans; accepting a track writes its boxes on all of them in one action, rejecting it hides it on all
of them. A box of an accepted track the person edits makes that frame a keyframe, and the
correction (the centre's offset in the box's own axes, the size, the heading) re-fits the track's
other frames: between two keyframes it fades linearly from one keyframe's correction to the other's,
beyond the last keyframe it holds (a pre-label's error is mostly the track's own: the size of a rigid
object, the centre of a side the scanner never saw). The offline driver annotates frames in order,
so only the frames after an edit are still to come, and none of them is a keyframe yet: the whole
correction carries to the end of the track.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import wrap_yaw
from sane.iou import bev_iou_matrix
from sane.proposals import MIN_SHOWN_SCORE

__all__ = ["ShownTracks", "refit_after_edit", "tracks_from_answer"]


@dataclass
class AnsweredTrack:
    """One track of the platform's ``track-proposals/`` answer, in ``AutoTrack``'s fields."""

    track_id: int
    frames: np.ndarray  # (T,) the task's frame indices
    boxes: np.ndarray  # (T, 7)
    class_name: str | None
    confidence: float


@dataclass
class _Answer:
    tracks: list


def tracks_from_answer(answer: list[dict]):
    """The platform's ``GET track-proposals/`` answer as ``ShownTracks`` reads labels."""
    return _Answer([AnsweredTrack(int(t["key"]), np.array([f["frame"] for f in t["frames"]], dtype=np.int64),
                                  np.array([f["box"] for f in t["frames"]], dtype=np.float64).reshape(-1, 7),
                                  t.get("class_name"), float(t["confidence"])) for t in answer])


def refit_after_edit(boxes: np.ndarray, k: int, edited) -> np.ndarray:
    """The track's boxes (T, 7) after the person set box ``k`` to ``edited``: box k is the edit; each
    later box takes the same correction (size change, centre offset in its own axes, turn); earlier
    boxes are kept (already done)."""
    out = np.asarray(boxes, dtype=np.float64).copy()
    edited = np.asarray(edited, dtype=np.float64).reshape(7)
    old = out[k].copy()
    c, s = np.cos(old[6]), np.sin(old[6])
    dx, dy = edited[0] - old[0], edited[1] - old[1]
    along, across = c * dx + s * dy, -s * dx + c * dy  # the offset in the box's own axes
    dz = edited[2] - old[2]
    dsize = edited[3:6] - old[3:6]
    dyaw = float(wrap_yaw(edited[6] - old[6]))
    out[k] = edited
    n = out.shape[0]
    if k + 1 < n:
        j = np.arange(k + 1, n)
        w = np.ones(j.size)  # no keyframe after this one: the correction holds to the track's end
        yaw = out[j, 6]
        cj, sj = np.cos(yaw), np.sin(yaw)
        out[j, 0] += w * (cj * along - sj * across)
        out[j, 1] += w * (sj * along + cj * across)
        out[j, 2] += w * dz
        out[j, 3:6] = np.maximum(out[j, 3:6] + dsize, 0.05)
        out[j, 6] = wrap_yaw(yaw + w * dyaw)
    return out


class ShownTracks:
    """A scene's track proposals (``sane.autolabel.AutoLabels``) the tool shows (confidence at least
    ``min_confidence``, as tasks.actions.annotation.track_proposals) and what the person did with them."""

    def __init__(self, labels, min_confidence: float = MIN_SHOWN_SCORE):
        self.tracks = {int(t.track_id): t for t in labels.tracks if t.confidence >= min_confidence}
        self.boxes = {k: np.asarray(t.boxes, dtype=np.float64).copy() for k, t in self.tracks.items()}
        self.owner: dict[int, int] = {}  # accepted track -> the object's track it labels
        self.rejected: set[int] = set()

    def _row(self, key: int, k: int) -> int | None:
        frames = self.tracks[key].frames
        j = int(np.searchsorted(frames, k))
        return j if j < frames.size and frames[j] == k else None

    def undecided_on(self, k: int) -> list[int]:
        """Tracks on frame ``k`` neither accepted nor rejected, the least confident first (the tool's list)."""
        keys = [key for key in self.tracks if key not in self.owner and key not in self.rejected
                and self._row(key, k) is not None]
        return sorted(keys, key=lambda key: (self.tracks[key].confidence, key))

    def offer(self, k: int, seen) -> tuple[int | None, float]:
        """The undecided track whose box on frame ``k`` overlaps ``seen`` most, and that BEV IoU."""
        keys = self.undecided_on(k)
        if not keys:
            return None, 0.0
        boxes = np.array([self.boxes[key][self._row(key, k)] for key in keys])
        ious = bev_iou_matrix(np.asarray(seen, dtype=np.float64).reshape(1, 7), boxes)[0]
        i = int(np.argmax(ious))
        return (keys[i], float(ious[i])) if ious[i] > 0 else (None, 0.0)

    def box(self, key: int, k: int):
        """(box, class) of track ``key`` on frame ``k``, or None where it has none."""
        j = self._row(key, k)
        return None if j is None else (self.boxes[key][j].copy(), self.tracks[key].class_name)

    def accept(self, key: int, owner: int) -> None:
        self.owner[int(key)] = int(owner)

    def reject(self, key: int) -> None:
        self.rejected.add(int(key))

    def accepted_for(self, owner: int) -> int | None:
        """The accepted track that labels the object's track ``owner`` (None: none)."""
        return next((key for key, o in self.owner.items() if o == owner), None)

    def edited(self, key: int, k: int, box) -> None:
        """The person's final box on frame ``k`` of accepted track ``key``: re-fit the later frames."""
        j = self._row(key, k)
        if j is not None and not np.allclose(self.boxes[key][j], box):
            self.boxes[key] = refit_after_edit(self.boxes[key], j, box)
