"""Synthetic worlds as ``sane.scene.Scene`` objects, the shape every reader yields.

All frames are ray-cast when the scene is made (labels need the points: an object is labelled only
where it returned points), and each frame's ``load_points`` hands out a copy of its stored array
(about 1.8 MB a frame at the default resolution). Every frame draws its sensor noise from its own
generator seeded by (seed, frame index), so ``render(make_world(cfg), k)`` on its own gives exactly
the points of frame k of ``make_scene(cfg)``.
"""

from __future__ import annotations

import numpy as np

from sane.scene import Frame, Scene
from sane.synthetic.config import SyntheticConfig, make_config
from sane.synthetic.render import labels, render
from sane.synthetic.world import World, make_world

# scene_with_objects starts from an empty, flat, static world unless told otherwise
_HAND_PLACED = dict(
    n_frames=1, n_cars=0, n_vans=0, n_trucks=0, n_pedestrians=0, n_cyclists=0, n_walls=0,
    n_poles=0, clutter=0, slope=0.0, bumps=0.0, ego_speed=0.0, road=False,
)


def hand_placed_config(seed: int = 0, **changes) -> SyntheticConfig:
    """The config ``scene_with_objects`` uses: one frame, static ego, flat empty ground, plain
    ground reflectance; ``changes`` override any field."""
    return make_config(None, **{**_HAND_PLACED, "seed": seed, **changes})


def _stored(arr: np.ndarray):
    return lambda: arr.copy()


def scene_from_world(world: World) -> Scene:
    """Render every frame of ``world`` into a Scene (layout "synthetic")."""
    cfg = world.config
    scene_id = f"synthetic-{int(cfg.seed)}"
    frames = []
    for k in range(world.n_frames):
        sweep = render(world, k)
        frames.append(
            Frame(
                scene_id=scene_id,
                index=k,
                frame_id=f"{k:06d}",
                load_points=_stored(sweep.points),
                labels=labels(world, k, sweep),
                pose=sweep.pose,
                timestamp=sweep.timestamp,
                calib=world.calib,
                source=f"synthetic:{int(cfg.seed)}:{k:06d}",
            )
        )
    return Scene(scene_id=scene_id, layout="synthetic", frames=frames, source="synthetic")


def make_scene(config: SyntheticConfig | None = None, objects=None, **changes) -> Scene:
    """A synthetic KITTI-like sequence: a street with traffic seen by a moving HDL-64E.

    ``config`` (default ``SyntheticConfig()``) with ``changes`` applied; ``objects`` adds
    hand-placed objects (see ``scene_with_objects``) to the random ones.

    >>> scene = make_scene(SyntheticConfig(seed=3, n_frames=2, horizontal_resolution=0.4))
    >>> scene.scene_id, scene.layout, len(scene.frames)
    ('synthetic-3', 'synthetic', 2)
    >>> scene.frames[1].points.dtype, scene.frames[1].points.shape[1]
    (dtype('float32'), 4)
    """
    cfg = make_config(config, **changes)
    return scene_from_world(make_world(cfg, objects))


def scene_with_objects(objects, seed: int = 0, **config) -> Scene:
    """Exactly the given objects on flat empty ground (unless ``config`` adds more), ray-cast.

    Each object is a dict: ``cls`` (Car, Van, Truck, Pedestrian, Person_sitting, Cyclist, Tram,
    Misc are labelled; Wall, Pole, Tree, Bush are background), ``box`` = [x, y, (z,) l, w, h, yaw]
    in frame 0's LiDAR frame (the world frame; any z is ignored, objects stand on the ground), and
    optionally ``velocity`` = (vx, vy) in m/s in that same frame. For a Pole, l and w are its
    diameter; for a Tree or Bush the box is the foliage's extent; a Pole may take ``sign_side``
    (+1 / -1) for a sign plate. Track ids follow the list order of the labelled objects (0, 1, ...).
    Objects move in straight lines at constant velocity; nothing checks that hand-placed objects
    stay clear of each other or of the ego vehicle. ``config`` takes any ``SyntheticConfig`` field; the
    defaults here are one frame, a static ego, flat ground, no random objects.

    An isolated car 10 m ahead:

    >>> s = scene_with_objects([{"cls": "Car", "box": [10, 0, 0, 4.2, 1.8, 1.5, 0]}])
    >>> s.frames[0].labels.classes
    ['Car']

    Two parked cars 0.5 m apart, bumper to bumper:

    >>> s = scene_with_objects([{"cls": "Car", "box": [12, 3, 0, 4.0, 1.8, 1.5, 0]},
    ...                         {"cls": "Car", "box": [16.5, 3, 0, 4.0, 1.8, 1.5, 0]}])
    >>> len(s.frames[0].labels)
    2

    A car driving at 8 m/s while the ego vehicle turns left, over 10 frames:

    >>> s = scene_with_objects([{"cls": "Car", "box": [15, -3.5, 0, 4.4, 1.8, 1.5, 0],
    ...                          "velocity": (8.0, 0.0)}],
    ...                        n_frames=10, ego_speed=6.0, ego_yaw_rate=0.3)
    >>> len(s.frames), s.has_poses
    (10, True)

    A car hidden behind a wall gets no label:

    >>> s = scene_with_objects([{"cls": "Wall", "box": [8, 0, 0, 0.5, 12, 4, 0]},
    ...                         {"cls": "Car", "box": [14, 0, 0, 4.2, 1.8, 1.5, 0]}])
    >>> len(s.frames[0].labels)
    0
    """
    return scene_from_world(make_world(hand_placed_config(seed, **config), objects))
