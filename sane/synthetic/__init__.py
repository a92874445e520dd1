"""Seeded synthetic LiDAR sequences, so the demo and the tests run with no data download.

A simulated HDL-64E (64 beams, +2 to -24.8 degrees, 0.17 degree columns, 100 m, 1.73 m above the
road) ray-casts a street: ground with a slope and smooth bumps, cars, vans, trucks, cyclists and
pedestrians built of boxes, cylinders and spheres, building facades, poles and porous vegetation.
Objects and the ego vehicle move; frames come at 10 Hz with poses, KITTI-like camera-2 calibration
and reference labels. Same seed, same arrays.

    from sane.synthetic import SyntheticConfig, make_scene, scene_with_objects
    scene = make_scene(SyntheticConfig(seed=7, n_frames=10))
    single = scene_with_objects([{"cls": "Car", "box": [10, 0, 0, 4.2, 1.8, 1.5, 0]}])

``make_world`` / ``render`` / ``labels`` give the pieces (per-point object indices included) for
tests that need the ground truth behind the points.
"""

from sane.synthetic.config import SyntheticConfig, make_config
from sane.synthetic.ground import Heightfield
from sane.synthetic.objects import BACKGROUND, LABELLED, SIZE_RANGES
from sane.synthetic.render import GROUND, Sweep, labels, render
from sane.synthetic.sensor import ELEVATIONS_DEG, beam_elevations, kitti_like_calibration, ray_grid
from sane.synthetic.sequence import (
    hand_placed_config,
    make_scene,
    scene_from_world,
    scene_with_objects,
)
from sane.synthetic.world import SimObject, World, make_world

__all__ = [
    "BACKGROUND",
    "ELEVATIONS_DEG",
    "GROUND",
    "Heightfield",
    "LABELLED",
    "SIZE_RANGES",
    "SimObject",
    "Sweep",
    "SyntheticConfig",
    "World",
    "beam_elevations",
    "hand_placed_config",
    "kitti_like_calibration",
    "labels",
    "make_config",
    "make_scene",
    "make_world",
    "ray_grid",
    "render",
    "scene_from_world",
    "scene_with_objects",
]
