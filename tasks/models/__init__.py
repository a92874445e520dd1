"""The annotation data model: projects, scenes, frames, proposals, reference labels, HITs, boxes.

Write logic lives in ``tasks.actions``; these classes only describe the data and its invariants.
Boxes everywhere use the engine's layout [x, y, z, l, w, h, yaw] in the frame's LiDAR coordinates.
"""

from tasks.models.geometry import BoxGeometry
from tasks.models.images import FrameImage
from tasks.models.learning import SegmenterModel, TrainingRun
from tasks.models.model_servers import ModelServer
from tasks.models.qa import ConsensusBox, QAReport
from tasks.models.scenes import (
    DontCareRegion,
    Experiment,
    Frame,
    PrecomputeRun,
    Project,
    Proposal,
    ReferenceBox,
    Scene,
    default_ontology,
)
from tasks.models.work import AnnotationEvent, AnnotationTask, Annotator, Assignment, Box, ToolSettings, new_token

__all__ = [
    "AnnotationEvent",
    "AnnotationTask",
    "Annotator",
    "Assignment",
    "Box",
    "BoxGeometry",
    "ConsensusBox",
    "DontCareRegion",
    "Experiment",
    "Frame",
    "FrameImage",
    "ModelServer",
    "PrecomputeRun",
    "Project",
    "Proposal",
    "QAReport",
    "ReferenceBox",
    "Scene",
    "SegmenterModel",
    "ToolSettings",
    "TrainingRun",
    "default_ontology",  # the migrations name tasks.models.default_ontology and tasks.models.new_token
    "new_token",
]
