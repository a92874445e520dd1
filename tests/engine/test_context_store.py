"""A saved and loaded one-click context gives the same clicks as the built one (sane.oneclick.store)."""

from __future__ import annotations

import numpy as np
import pytest

from sane.errors import InputError
from sane.metrics import scored_objects, simulated_click
from sane.oneclick import OneClickParams, build_context, one_click
from sane.oneclick.store import context_from_bytes, context_to_bytes
from sane.segmentation.base import SegmentationResult
from sane.synthetic import scene_with_objects

OBJECTS = [{"cls": "Car", "box": [10, 0, 0, 4.2, 1.8, 1.5, 0.3]},
           {"cls": "Car", "box": [15, -5, 0, 4.0, 1.7, 1.5, 0.8]},
           {"cls": "Pedestrian", "box": [8, 4, 0, 0.6, 0.6, 1.7, 0.0]}]


def _same_clicks(built, loaded, clicks):
    prm = OneClickParams()
    for click in clicks:
        a, b = one_click(built, click, prm).to_dict(), one_click(loaded, click, prm).to_dict()
        a["diagnostics"].pop("ms", None)
        b["diagnostics"].pop("ms", None)
        assert a == b


def _assert_same_context(built, loaded):
    for name in ("fg_index", "fg_xyz", "vox_centres", "vox_of_fg", "vox_order", "vox_start", "vox_range",
                 "vox_hag", "grow_xyz", "bounds"):
        x, y = getattr(built, name), getattr(loaded, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert np.array_equal(built.ground.heights, loaded.ground.heights)
    assert np.array_equal(built.ground.origin, loaded.ground.origin) and built.ground.cell == loaded.ground.cell
    assert np.array_equal(built.range_image.nearest, loaded.range_image.nearest)
    assert np.array_equal(built.segmentation.class_ids, loaded.segmentation.class_ids)
    assert np.array_equal(built.segmentation.confidence, loaded.segmentation.confidence)
    assert built.segmenter == loaded.segmenter and built.voxel == loaded.voxel


@pytest.fixture(scope="module")
def frame():
    return scene_with_objects(OBJECTS).frames[0]


def test_loaded_context_clicks_like_the_built_one(frame):
    built = build_context(frame.points)
    loaded = context_from_bytes(context_to_bytes(built), frame.points)
    _assert_same_context(built, loaded)
    keep, inside = scored_objects(frame.points, frame.labels.boxes, frame.labels.classes, 1)
    clicks = [simulated_click(frame.points, frame.labels.boxes[m], inside[:, m]) for m in keep]
    clicks += [[5.0, 40.0, 30.0], [10.0, 0.0, -1.7]]  # the sky, the ground
    assert len(keep) >= 2
    _same_clicks(built, loaded, clicks)


def test_given_segmentation_is_checked(frame):
    ids = build_context(frame.points).segmentation.class_ids
    seg = SegmentationResult(ids.copy(), np.ones(ids.shape[0], np.float32), info={"segmenter": "precomputed"})
    built = build_context(frame.points, segmentation=seg)
    blob = context_to_bytes(built)
    loaded = context_from_bytes(blob, frame.points, SegmentationResult(ids.copy(), seg.confidence.copy()))
    _assert_same_context(built, loaded)
    other = ids.copy()
    other[np.flatnonzero(other)[:5]] = 0
    with pytest.raises(InputError):
        context_from_bytes(blob, frame.points, SegmentationResult(other, seg.confidence.copy()))


def test_foreign_or_broken_blobs_are_refused(frame):
    blob = context_to_bytes(build_context(frame.points))
    for bad in (b"", b"not a zip", blob[: len(blob) // 2]):
        with pytest.raises(InputError):
            context_from_bytes(bad, frame.points)
    with pytest.raises(InputError):
        context_from_bytes(blob, frame.points[:-1])


def test_frame_without_foreground_round_trips():
    pts = np.array([[5.0, 0.0, -1.73, 0.1], [6.0, 1.0, -1.73, 0.1], [7.0, -1.0, -1.72, 0.2]], np.float32)
    built = build_context(pts)
    loaded = context_from_bytes(context_to_bytes(built), pts)
    assert loaded.n_voxels == built.n_voxels and (loaded.tree is None) == (built.tree is None)
    _same_clicks(built, loaded, [[5.0, 0.0, -1.0]])


def test_real_kitti_frame(kitti_tracking_dir):
    path = kitti_tracking_dir / "training" / "velodyne" / "0000" / "000000.bin"
    if not path.is_file():
        pytest.skip(f"{path} not there")
    points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    built = build_context(points)
    loaded = context_from_bytes(context_to_bytes(built), points.copy())
    _assert_same_context(built, loaded)
    _same_clicks(built, loaded, built.fg_xyz[:: max(1, built.fg_xyz.shape[0] // 40)])
