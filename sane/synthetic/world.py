"""The synthetic world: ground, objects with their motion, ego trajectory and poses.

Objects move at constant velocity (no turning); their box bottom follows the ground height under
the box centre. Random objects are placed by rejection sampling against everything already placed
and against the ego vehicle's path, checked at every frame time, so nothing ever intersects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sane.boxes import wrap_yaw
from sane.errors import InputError
from sane.scene import Calibration
from sane.synthetic.config import SyntheticConfig
from sane.synthetic.ground import Heightfield
from sane.synthetic.objects import ALL_CLASSES, LABELLED, Parts, build_parts, sample_size
from sane.synthetic.sensor import RayGrid, beam_elevations, kitti_like_calibration, ray_grid

ROAD_Y = 1.75  # world y of the road centreline: the ego starts in the inner right-hand lane
LANES = (-5.25, -1.75, 1.75, 5.25)  # lane centres, road coordinates; v < 0 drives +x
BIKE_LANE, PARKING, POLE_LINE = 7.75, 9.6, 11.1
SIDEWALK = (10.7, 15.0)
EGO_SIZE = (4.6, 1.9)  # ego footprint kept free of objects (plus a margin)
GAP = 0.4  # smallest gap between randomly placed objects, metres
_TRIES = 60


@dataclass
class SimObject:
    """One object of the world, at constant velocity."""

    cls: str
    size: np.ndarray  # (3,) l, w, h
    position: np.ndarray  # (2,) world x, y of the box centre at t = 0
    yaw: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) world, m/s
    track_id: int = -1  # >= 0 for labelled objects
    parts: Parts | None = None
    sign_side: float = 0.0  # poles: +-1 puts a sign plate on that side (object y)

    @property
    def labelled(self) -> bool:
        return self.track_id >= 0

    def xy(self, t):
        """(..., 2) world centre at times t."""
        return self.position + np.multiply.outer(np.asarray(t, dtype=np.float64), self.velocity)


@dataclass
class World:
    config: SyntheticConfig
    ground: Heightfield
    grid: RayGrid
    objects: list[SimObject]
    times: np.ndarray  # (n_frames,) seconds
    ego_xy: np.ndarray  # (n_frames, 2)
    ego_yaw: np.ndarray  # (n_frames,)
    poses: np.ndarray  # (n_frames, 4, 4) world_from_lidar
    calib: Calibration
    road_y: float = ROAD_Y
    # all objects' primitives, concatenated (part -> object index in part_obj)
    part_obj: np.ndarray = field(default=None, repr=False)
    parts: Parts = field(default=None, repr=False)

    def __post_init__(self):
        if self.objects:
            ps = [o.parts for o in self.objects]
            self.part_obj = np.concatenate(
                [np.full(len(p), i, dtype=np.int64) for i, p in enumerate(ps)]
            )
            self.parts = Parts(*(np.concatenate([getattr(p, f) for p in ps]) for f in
                                 ("kind", "centre", "half", "intensity", "porosity", "jitter")))
        else:
            self.part_obj = np.zeros(0, dtype=np.int64)
            self.parts = Parts(np.zeros(0, np.int8), np.zeros((0, 3)), np.zeros((0, 3)),
                               np.zeros(0), np.zeros(0), np.zeros(0))

    @property
    def n_frames(self) -> int:
        return int(self.times.size)

    def object_state(self, k: int):
        """World centre xy (O, 2), bottom z (O,) and yaw (O,) of every object at frame k."""
        t = self.times[k]
        if not self.objects:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        xy = np.array([o.xy(t) for o in self.objects])
        zb = self.ground.height(xy[:, 0], xy[:, 1])
        yaw = np.array([o.yaw for o in self.objects])
        return xy, zb, yaw

    def world_boxes(self, k: int) -> np.ndarray:
        """(O, 7) boxes of all objects at frame k in the world frame (geometric centre)."""
        xy, zb, yaw = self.object_state(k)
        if not self.objects:
            return np.zeros((0, 7))
        size = np.array([o.size for o in self.objects])
        return np.column_stack([xy, zb + size[:, 2] / 2, size, wrap_yaw(yaw)])


# --- ego motion ------------------------------------------------------------------------------


def ego_trajectory(cfg: SyntheticConfig, times: np.ndarray):
    """Constant speed and yaw rate from the origin heading +x: (n, 2) positions, (n,) yaws."""
    v, w = float(cfg.ego_speed), float(cfg.ego_yaw_rate)
    yaw = w * times
    if abs(w) < 1e-9:
        xy = np.column_stack([v * times, np.zeros_like(times)])
    else:
        xy = np.column_stack([v / w * np.sin(yaw), v / w * (1.0 - np.cos(yaw))])
    return xy, yaw


def poses_for(ground: Heightfield, ego_xy: np.ndarray, ego_yaw: np.ndarray, h: float):
    """Level sensor poses (rotation about z only) riding ``h`` above the ground."""
    n = ego_yaw.size
    poses = np.tile(np.eye(4), (n, 1, 1))
    c, s = np.cos(ego_yaw), np.sin(ego_yaw)
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    poses[:, 0, 3], poses[:, 1, 3] = ego_xy[:, 0], ego_xy[:, 1]
    poses[:, 2, 3] = ground.height(ego_xy[:, 0], ego_xy[:, 1]) + h
    # frame 0 is exactly the world frame (the ground field is built so that this holds)
    return poses


# --- footprints and overlap --------------------------------------------------------------------


def rects_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test of BEV rectangles [x, y, l, w, yaw], broadcast over leading axes."""
    t = b[..., :2] - a[..., :2]
    axes = []
    for r in (a, b):
        c, s = np.cos(r[..., 4]), np.sin(r[..., 4])
        axes += [(c, s), (-s, c)]
    sep = np.zeros(np.broadcast_shapes(a.shape[:-1], b.shape[:-1]), dtype=bool)

    def radius(r, lx, ly):
        c, s = np.cos(r[..., 4]), np.sin(r[..., 4])
        return (r[..., 2] / 2 * np.abs(c * lx + s * ly)
                + r[..., 3] / 2 * np.abs(-s * lx + c * ly))

    for lx, ly in axes:
        sep |= np.abs(t[..., 0] * lx + t[..., 1] * ly) > radius(a, lx, ly) + radius(b, lx, ly)
    return ~sep


def footprints(obj: SimObject, times: np.ndarray, margin: float) -> np.ndarray:
    """(n, 5) BEV rectangles of an object at the frame times, grown by margin/2 each side."""
    xy = obj.xy(times)
    n = times.size
    return np.column_stack([
        xy, np.full(n, obj.size[0] + margin), np.full(n, obj.size[1] + margin),
        np.full(n, obj.yaw),
    ])


class _Occupancy:
    """Footprints already taken, at each frame time."""

    def __init__(self, times: np.ndarray):
        self.times = times
        self.rects = np.zeros((0, times.size, 5))

    def add_rects(self, rects: np.ndarray):
        self.rects = np.concatenate([self.rects, rects[None]], axis=0)

    def add(self, obj: SimObject, margin: float = GAP):
        self.add_rects(footprints(obj, self.times, margin))

    def free(self, obj: SimObject, margin: float = GAP) -> bool:
        if self.rects.shape[0] == 0:
            return True
        cand = footprints(obj, self.times, margin)
        return not bool(rects_overlap(self.rects, cand[None]).any())


# --- objects -----------------------------------------------------------------------------------


def parse_objects(objects, rng: np.random.Generator, ground: Heightfield) -> list[SimObject]:
    """Hand-placed objects: dicts {"cls", "box": [x, y, (z,) l, w, h, yaw], "velocity": (vx, vy)}.

    Coordinates are those of frame 0's LiDAR frame (= the world frame). z, if given, is ignored:
    every object stands on the ground.
    """
    out = []
    for i, spec in enumerate(objects or ()):
        if not isinstance(spec, dict) or "cls" not in spec or "box" not in spec:
            raise InputError(f"synthetic object {i}: need a dict with 'cls' and 'box'")
        cls = spec["cls"]
        if cls not in ALL_CLASSES:
            raise InputError(
                f"synthetic object {i}: class {cls!r} unknown; use one of {ALL_CLASSES}"
            )
        box = np.asarray(spec["box"], dtype=np.float64).reshape(-1)
        if box.size == 7:
            box = box[[0, 1, 3, 4, 5, 6]]
        if box.size != 6 or not np.all(np.isfinite(box)) or np.any(box[2:5] <= 0):
            raise InputError(f"synthetic object {i}: box must be [x, y, (z,) l, w, h, yaw] with "
                             f"positive sizes, got {spec['box']!r}")
        vel = np.asarray(spec.get("velocity", (0.0, 0.0)), dtype=np.float64).reshape(-1)[:2]
        if vel.size != 2 or not np.all(np.isfinite(vel)):
            raise InputError(f"synthetic object {i}: velocity must be (vx, vy)")
        obj = SimObject(cls, box[2:5].copy(), box[:2].copy(), float(wrap_yaw(box[5])), vel,
                        sign_side=float(spec.get("sign_side", 0.0)))
        obj.parts = build_parts(cls, obj.size, rng, sink=_sink(ground, obj),
                                sign_side=obj.sign_side)
        out.append(obj)
    return out


def _sink(ground: Heightfield, obj: SimObject) -> float:
    """How far below the ground under its centre a static background object must reach so that
    it meets the ground everywhere under its footprint."""
    if obj.cls in LABELLED:
        return 0.0
    hl, hw = obj.size[0] / 2, obj.size[1] / 2
    c, s = np.cos(obj.yaw), np.sin(obj.yaw)
    u = np.linspace(-1, 1, 9)
    lx, ly = np.meshgrid(u * hl, u * hw)
    x = obj.position[0] + c * lx - s * ly
    y = obj.position[1] + s * lx + c * ly
    z = ground.height(x, y)
    return float(ground.height(*obj.position) - z.min()) + 0.3


def _place(occ: _Occupancy, rng, make, ground: Heightfield, margin: float = GAP):
    """Draw candidates from ``make(rng)`` until one fits; None after _TRIES failures."""
    for _ in range(_TRIES):
        obj = make(rng)
        if occ.free(obj, margin):
            obj.parts = build_parts(obj.cls, obj.size, rng, sink=_sink(ground, obj),
                                    sign_side=obj.sign_side)
            occ.add(obj, margin)
            return obj
    return None


def random_objects(cfg: SyntheticConfig, rng: np.random.Generator, ground: Heightfield,
                   times: np.ndarray, ego_xy: np.ndarray, ego_yaw: np.ndarray,
                   fixed: list[SimObject]) -> list[SimObject]:
    """Background and road users along the road, none overlapping ``fixed`` or the ego path."""
    occ = _Occupancy(times)
    ego = np.column_stack([ego_xy, np.full(times.size, EGO_SIZE[0] + 2.0),
                           np.full(times.size, EGO_SIZE[1] + 1.0), ego_yaw])
    occ.add_rects(ego)
    for obj in fixed:
        occ.add(obj, 0.0)
    reach = 0.75 * cfg.max_range
    x_lo, x_hi = ego_xy[:, 0].min() - reach, ego_xy[:, 0].max() + reach
    t_mid = times[-1] / 2
    out: list[SimObject] = []

    def side(r):
        return -1.0 if r.random() < 0.5 else 1.0

    def static(cls, v_of, yaw_of=lambda r, s: 0.0, sign=False):
        def make(r):
            s = side(r)
            size = sample_size(cls, r)
            obj = SimObject(cls, size, np.array([r.uniform(x_lo, x_hi), ROAD_Y + v_of(r, s, size)]),
                            float(wrap_yaw(yaw_of(r, s))))
            if sign and r.random() < 0.3:
                obj.sign_side = -s  # the plate faces the road
            return obj
        return make

    def mover(cls, v_of, speed_of, stop_p, yaw_noise=0.0):
        def make(r):
            s = side(r)
            size = sample_size(cls, r)
            yaw = (0.0 if s < 0 else -np.pi) + r.normal(0.0, yaw_noise)
            speed = 0.0 if r.random() < stop_p else speed_of(r)
            vel = speed * np.array([np.cos(yaw), np.sin(yaw)])
            mid = np.array([r.uniform(x_lo, x_hi), ROAD_Y + v_of(r, s, size)])
            return SimObject(cls, size, mid - vel * t_mid, float(wrap_yaw(yaw)), vel)
        return make

    def vehicle(cls, speed_range):
        def make(r):
            if r.random() < cfg.parked_fraction:
                s = side(r)
                size = sample_size(cls, r)
                yaw = (0.0 if s < 0 else -np.pi) + r.normal(0.0, 0.03)
                v = s * (PARKING + (size[1] - 1.8) / 2) + r.normal(0.0, 0.1)
                return SimObject(cls, size, np.array([r.uniform(x_lo, x_hi), ROAD_Y + v]),
                                 float(wrap_yaw(yaw)))
            lane = LANES[int(r.integers(len(LANES)))]
            s = -1.0 if lane < 0 else 1.0
            size = sample_size(cls, r)
            yaw = 0.0 if s < 0 else -np.pi
            vel = r.uniform(*speed_range) * np.array([np.cos(yaw), np.sin(yaw)])
            mid = np.array([r.uniform(x_lo, x_hi), ROAD_Y + lane + r.normal(0.0, 0.1)])
            return SimObject(cls, size, mid - vel * t_mid, float(wrap_yaw(yaw)), vel)
        return make

    plan = [
        (cfg.n_walls, static("Wall", lambda r, s, z: s * (r.uniform(15.5, 19.0) + z[1] / 2),
                             lambda r, s: r.normal(0.0, 0.02)), 1.0),
        (cfg.n_poles, static("Pole", lambda r, s, z: s * POLE_LINE, sign=True), GAP),
    ]
    out_static = []
    for n, make, margin in plan:
        for _ in range(int(n)):
            obj = _place(occ, rng, make, ground, margin)
            if obj is not None:
                out_static.append(obj)
    tree = static("Tree", lambda r, s, z: s * r.uniform(13.0, 14.5),
                  lambda r, s: r.uniform(-np.pi, np.pi))
    bush = static("Bush", lambda r, s, z: s * r.uniform(14.0, 15.0),
                  lambda r, s: r.uniform(-np.pi, np.pi))
    for _ in range(int(cfg.clutter)):
        make = tree if rng.random() < 0.4 else bush
        obj = _place(occ, rng, make, ground)
        if obj is not None:
            out_static.append(obj)
    road_users = (
        [(vehicle("Truck", (5.0, 11.0)))] * int(cfg.n_trucks)
        + [vehicle("Van", (5.0, 13.0))] * int(cfg.n_vans)
        + [vehicle("Car", (5.0, 14.0))] * int(cfg.n_cars)
        + [mover("Cyclist", lambda r, s, z: s * BIKE_LANE + r.normal(0, 0.15),
                 lambda r: r.uniform(3.0, 6.0), 0.1)] * int(cfg.n_cyclists)
        + [mover("Pedestrian", lambda r, s, z: s * r.uniform(11.7, 14.3),
                 lambda r: r.uniform(0.8, 1.6), 0.25, yaw_noise=0.1)] * int(cfg.n_pedestrians)
    )
    for make in road_users:
        obj = _place(occ, rng, make, ground)
        if obj is not None:
            out.append(obj)
    return out_static + out


def make_world(cfg: SyntheticConfig, objects=None) -> World:
    """Build the world for ``cfg`` (random objects) plus hand-placed ``objects`` (see
    ``parse_objects``). Labelled objects get track ids in order: hand-placed ones first."""
    cfg.validate()
    rng = np.random.default_rng([int(cfg.seed), 0x5A4E])
    times = np.arange(int(cfg.n_frames)) / float(cfg.frame_rate)
    z0 = -float(cfg.sensor_height)
    if cfg.slope == 0 and cfg.bumps == 0:
        ground = Heightfield.flat(z0)
    else:
        ground = Heightfield.random(rng, float(cfg.slope), float(cfg.bumps), z0)
    ego_xy, ego_yaw = ego_trajectory(cfg, times)
    poses = poses_for(ground, ego_xy, ego_yaw, float(cfg.sensor_height))
    fixed = parse_objects(objects, rng, ground)
    rand = random_objects(cfg, rng, ground, times, ego_xy, ego_yaw, fixed)
    all_objects = fixed + rand
    next_id = 0
    for obj in all_objects:
        if obj.cls in LABELLED:
            obj.track_id = next_id
            next_id += 1
    elevations = beam_elevations(int(cfg.beams), float(cfg.elevation_top), float(cfg.elevation_bottom))
    return World(cfg, ground, ray_grid(float(cfg.horizontal_resolution), elevations), all_objects, times,
                 ego_xy, ego_yaw, poses, kitti_like_calibration())
