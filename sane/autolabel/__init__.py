"""Offboard auto-labelling of a whole sequence: detect every frame, link the detections into
tracks, then refine each track from all of its frames (``pipeline.autolabel_scene``).

``detect`` gives the per-frame detections (the proposals and their learned score), ``refine`` one
track's boxes (one size, near faces kept, a smoothed trajectory, the heading from the motion or the
shape, a confidence from the evidence). Pure numpy and scipy; no Django.
"""

from sane.autolabel.detect import Detections, detect_frame
from sane.autolabel.pipeline import AutoLabels, AutoTrack, autolabel_scene, refine_linked
from sane.autolabel.refine import refine_track

__all__ = ["AutoLabels", "AutoTrack", "Detections", "autolabel_scene", "detect_frame", "refine_linked",
           "refine_track"]
