"""Pointwise segmentation. This package's ``__init__`` never imports torch: only the learned
segmenters' modules do, when they are used."""

from sane.segmentation.base import (  # noqa: F401
    BACKGROUND,
    CLASS_NAMES,
    CYCLIST,
    PEDESTRIAN,
    UNKNOWN_FOREGROUND,
    VEHICLE,
    SegmentationResult,
    Segmenter,
    class_id_for,
    default_segmenter_name,
    get_segmenter,
    register_segmenter,
)
