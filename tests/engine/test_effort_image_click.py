"""The effort benchmark's opt-in image click: a frame with a camera clicks in the image, one without
in the points, and the default run never looks at images."""

from __future__ import annotations

import numpy as np
import pytest

from sane.bench import effort as bench
from sane.camera import kitti_camera
from sane.effort import choose_assist
from sane.effort.policy import annotate_object
from sane.effort.run import effort_records
from sane.scene import FrameImage
from sane.synthetic import scene_with_objects

OBJECTS = [{"cls": "Car", "box": [12, 1, 0, 4.2, 1.8, 1.5, 0.2]},
           {"cls": "Car", "box": [22, -4, 0, 4.0, 1.7, 1.5, 1.0]},
           {"cls": "Pedestrian", "box": [9, 4, 0, 0.8, 0.6, 1.7, 0.0]},
           {"cls": "Car", "box": [-12, 3, 0, 4.2, 1.8, 1.5, 0.0]}]  # behind: no camera sees it


def _scene(with_camera: bool):
    scene = scene_with_objects(OBJECTS)
    if with_camera:
        for frame in scene.frames:  # the file is never read by the benchmark
            frame.images = [FrameImage(kitti_camera(frame.calib), "/nonexistent/000000.png")]
    return scene


def _run(with_camera: bool, image_click: bool):
    records, changes = effort_records([_scene(with_camera)], ["oneclick", "full"], image_click=image_click)
    return records, bench.summarize(records, changes, 0.7, "skilled", image_click=image_click)


def test_choose_assist_offers_the_image_click_before_the_points():
    assert choose_assist(("oneclick",), has_previous=False, can_click=True, can_image_click=True) == "image_click"
    assert choose_assist(("oneclick",), has_previous=False, can_click=True) == "oneclick"
    assert choose_assist(("baseline",), has_previous=False, can_click=True, can_image_click=True) == "draw"


def test_the_flag_clicks_in_the_image_where_a_camera_sees_the_object():
    records, out = _run(with_camera=True, image_click=True)
    assert out["image_click"] is True
    oneclick = {r["track"]: r["assist"] for r in records if r["config"] == "oneclick"}
    assert oneclick == {0: "image_click", 1: "image_click", 2: "image_click", 3: "oneclick"}  # 3: behind
    assert out["configurations"]["oneclick"]["assists"]["image_click"] == 3
    assert out["configurations"]["oneclick"]["assists"]["oneclick"] == 1
    assert out["configurations"]["oneclick"]["mean_iou"] > 0.7
    full = {r["track"]: r["assist"] for r in records if r["config"] == "full"}
    assert full[2] == "image_click"  # proposals come first; the pedestrian has none
    assert out["configurations"]["full"]["assists"]["image_click"] == 1
    clicked = [r for r in records if r["assist"] == "image_click"]
    assert all(r["kinds"].get("click") == 1 and r["start_iou_seen"] > 0 for r in clicked)


def test_without_a_camera_or_the_flag_nothing_changes():
    plain_records, plain = _run(with_camera=True, image_click=False)
    no_cam_records, no_cam = _run(with_camera=False, image_click=True)
    assert "image_click" not in plain and "image_click" not in plain["configurations"]["full"]["assists"]
    assert not any(r["assist"] == "image_click" for r in plain_records + no_cam_records)
    del no_cam["image_click"], no_cam["configurations"]["full"]["assists"]["image_click"]
    del no_cam["configurations"]["oneclick"]["assists"]["image_click"]
    assert no_cam == plain  # frames without images click in the points exactly as before


def test_a_failed_image_click_falls_back_to_the_points():
    seen = np.array([10.0, 0.0, -0.9, 4.0, 1.7, 1.5, 0.0])
    trace = annotate_object(("oneclick",), seen, cls="Car", click=seen[:3],
                            oneclick_fn=lambda _c: (seen.copy(), "Car"),
                            image_click_fn=lambda: {"ok": False, "box": None, "class_name": None, "click": None})
    assert trace.assist == "oneclick" and trace.failed == ["image_click"]
    assert [s.action for s in trace.steps] == ["image_click", "oneclick"]
    assert trace.actions == 2


@pytest.mark.parametrize("image_click", [False, True])
def test_the_cli_flag(image_click):
    import argparse

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    argv = ["--data", "x"] + (["--image-click"] if image_click else [])
    assert parser.parse_args(argv).image_click is image_click
