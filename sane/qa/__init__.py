"""Quality assurance of multi-worker annotations: matching, consensus, agreement and gold scores.

Several workers annotate the same frames and nothing says which of them is right, so their boxes
are grouped into clusters (one per object and frame, ``clusters``) and a robust consensus box is
taken from each (``consensus``). Workers are then scored the paper's way (``matching``) against
the consensus (``agreement``) and, on gold frames, against reference boxes (``gold``); identities
are scored apart (``tracks``), and the scores feed each worker's trust (``trust``).
"""

from sane.qa.agreement import aggregate
from sane.qa.consensus import consensus_box, consensus_yaw, weighted_median
from sane.qa.matching import match_boxes, score_boxes, summarize
from sane.qa.records import (
    DEFAULT_TRUST,
    QA_VERSION,
    Annotation,
    Cluster,
    Match,
    QAParams,
    QAResult,
)
from sane.qa.tracks import track_consistency
from sane.qa.trust import quality, trust_update

__all__ = [
    "DEFAULT_TRUST",
    "QA_VERSION",
    "Annotation",
    "Cluster",
    "Match",
    "QAParams",
    "QAResult",
    "aggregate",
    "consensus_box",
    "consensus_yaw",
    "match_boxes",
    "quality",
    "score_boxes",
    "summarize",
    "track_consistency",
    "trust_update",
    "weighted_median",
]
