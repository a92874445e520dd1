"""The records QA reads and writes, kept apart so every step can share them without importing
another step; ``to_dict`` is the plain JSON the platform stores in a task's report."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import asdict, dataclass, field

import numpy as np

QA_VERSION = "qa-1"
DEFAULT_TRUST = 1.0


@dataclass(frozen=True)
class QAParams:
    """Thresholds of the QA module (recorded in every report)."""

    match_iou: float = 0.3  # two workers' boxes are the same object at BEV IoU >= this
    score_iou: float = 0.0  # a box matches a reference/consensus box at IoU > this (0: any overlap)
    min_agreement: float = 0.5  # a cluster is in the result when MORE than this share of workers has it

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Annotation:
    """One box of one worker (or of the reference) on one frame."""

    frame: Hashable
    track_id: int
    class_name: str
    box: np.ndarray


@dataclass
class Match:
    """Hungarian pairs (index into A, index into B, BEV IoU), sorted by index into A."""

    rows: np.ndarray
    cols: np.ndarray
    ious: np.ndarray

    def __len__(self) -> int:
        return int(self.rows.size)


@dataclass
class Cluster:
    """Boxes of different workers on one frame that show the same object, and their consensus."""

    frame: Hashable
    box: np.ndarray  # (7,) consensus
    class_name: str
    members: list[tuple[str, int]]  # (worker, index into that worker's annotations)
    member_ious: np.ndarray  # each member's BEV IoU with the consensus box
    agreement: float  # share of workers with a box in the cluster
    weighted_agreement: float  # share of the total trust
    in_result: bool  # agreement above params.min_agreement
    track_id: int = -1  # consensus track

    def to_dict(self, index: int) -> dict:
        return {
            "cluster": index,
            "frame": jsonable(self.frame),
            "box": [float(v) for v in self.box],
            "class": self.class_name,
            "track_id": int(self.track_id),
            "support": len(self.members),
            "agreement": float(self.agreement),
            "weighted_agreement": float(self.weighted_agreement),
            "in_result": bool(self.in_result),
            "members": [{"worker": w, "index": int(i), "iou": float(iou)}
                        for (w, i), iou in zip(self.members, self.member_ious)],
        }


@dataclass
class QAResult:
    """Everything ``aggregate`` finds for one task; ``to_dict`` is plain JSON."""

    workers: list[str]
    clusters: list[Cluster]
    agreement: dict[str, dict]  # worker -> summary vs consensus (+ "ious", "boxes", "extra_boxes")
    agreement_tracks: dict[str, dict]  # worker -> track consistency vs consensus tracks
    gold: dict[str, dict] = field(default_factory=dict)  # worker -> summary vs reference (+ "ious")
    gold_tracks: dict[str, dict] = field(default_factory=dict)
    consensus_gold: dict | None = None  # the result clusters vs reference
    gold_frames: list = field(default_factory=list)
    params: QAParams = field(default_factory=QAParams)
    trust: dict[str, float] = field(default_factory=dict)

    def result_clusters(self) -> list[Cluster]:
        return [c for c in self.clusters if c.in_result]

    def to_dict(self) -> dict:
        return {
            "version": QA_VERSION,
            "params": self.params.to_dict(),
            "workers": list(self.workers),
            "trust": {w: float(t) for w, t in self.trust.items()},
            "clusters": [c.to_dict(i) for i, c in enumerate(self.clusters)],
            "agreement": self.agreement,
            "agreement_tracks": self.agreement_tracks,
            "gold_frames": [jsonable(f) for f in self.gold_frames],
            "gold": self.gold,
            "gold_tracks": self.gold_tracks,
            "consensus_gold": self.consensus_gold,
        }


def jsonable(value):
    """A frame id as JSON takes it (numpy scalars become Python ones)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def sort_key(frame):
    """Frames sort numbers first, then names: ids may be ints in one task and strings in another."""
    return (0, frame, "") if isinstance(frame, (int, np.integer, float)) else (1, 0, str(frame))
