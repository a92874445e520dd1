"""What each kind of object looks like: sizes drawn from KITTI-like ranges, built of primitives.

A labelled object's primitives all lie inside its box (l along x, the box bottom at z = 0 of the
object frame), so every return it gives is a point of its reference box (up to range noise) and
the box's top and footprint are reached by a surface, as on real vehicles. Background objects
(walls, poles, trees, bushes) reach ``sink`` metres below z = 0 so that on sloped ground they stand
in the road, never float above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.errors import InputError
from sane.synthetic.shapes import BOX, CYLINDER, SPHERE

LABELLED = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc")
BACKGROUND = ("Wall", "Pole", "Tree", "Bush")
ALL_CLASSES = LABELLED + BACKGROUND

# (l, w, h) uniform ranges in metres
SIZE_RANGES = {
    "Car": ((3.5, 4.8), (1.5, 1.9), (1.4, 1.6)),
    "Van": ((4.5, 5.5), (1.9, 2.1), (1.9, 2.4)),
    "Truck": ((6.5, 11.0), (2.3, 2.6), (2.8, 3.6)),
    "Pedestrian": ((0.5, 0.9), (0.5, 0.8), (1.5, 1.9)),
    "Person_sitting": ((0.8, 1.0), (0.5, 0.6), (1.1, 1.3)),
    "Cyclist": ((1.6, 1.9), (0.5, 0.7), (1.6, 1.8)),
    "Tram": ((12.0, 16.0), (2.4, 2.6), (3.3, 3.6)),
    "Misc": ((1.0, 3.0), (0.8, 2.0), (1.0, 2.0)),
    "Wall": ((8.0, 40.0), (0.4, 0.6), (3.0, 10.0)),
    "Pole": ((0.12, 0.3), (0.12, 0.3), (3.5, 8.0)),
    "Tree": ((3.0, 5.0), (3.0, 5.0), (4.0, 8.0)),
    "Bush": ((1.0, 2.5), (0.8, 1.8), (0.6, 1.4)),
}


@dataclass
class Parts:
    """Primitives in an object's frame, aligned arrays of length P."""

    kind: np.ndarray  # (P,) BOX | CYLINDER | SPHERE
    centre: np.ndarray  # (P, 3) relative to the object's bottom centre
    half: np.ndarray  # (P, 3) half sizes (cylinder: semi-axes, half height; sphere: radius)
    intensity: np.ndarray  # (P,) reflectance of the surface
    porosity: np.ndarray  # (P,) chance that a ray passes through (foliage, bicycle wheels)
    jitter: np.ndarray  # (P,) extra range noise sigma (foliage depth)

    def __len__(self) -> int:
        return int(self.kind.size)


class _Builder:
    def __init__(self):
        self.rows = []

    def add(self, kind, centre, half, intensity, porosity=0.0, jitter=0.0):
        self.rows.append((kind, centre, half, intensity, porosity, jitter))

    def box(self, x0, x1, y0, y1, z0, z1, intensity, **kw):
        self.add(BOX, ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
                 (abs(x1 - x0) / 2, abs(y1 - y0) / 2, abs(z1 - z0) / 2), intensity, **kw)

    def cylinder(self, x, y, a, b, z0, z1, intensity, **kw):
        self.add(CYLINDER, (x, y, (z0 + z1) / 2), (a, b, (z1 - z0) / 2), intensity, **kw)

    def sphere(self, x, y, z, r, intensity, **kw):
        self.add(SPHERE, (x, y, z), (r, r, r), intensity, **kw)

    def parts(self) -> Parts:
        kind, centre, half, inten, por, jit = zip(*self.rows)
        return Parts(
            np.array(kind, dtype=np.int8),
            np.array(centre, dtype=np.float64),
            np.array(half, dtype=np.float64),
            np.array(inten, dtype=np.float64),
            np.array(por, dtype=np.float64),
            np.array(jit, dtype=np.float64),
        )


def sample_size(cls: str, rng: np.random.Generator) -> np.ndarray:
    """(l, w, h) drawn from the class's range."""
    return np.array([rng.uniform(lo, hi) for lo, hi in SIZE_RANGES[cls]])


def build_parts(cls: str, size, rng: np.random.Generator, sink: float = 0.3,
                sign_side: float = 0.0) -> Parts:
    """The primitives of one object of class ``cls`` with box size (l, w, h).

    ``sink``: how far background objects reach below their base; ``sign_side``: for poles, +1 or -1
    puts a sign plate on that side (object y), 0 none.
    """
    if cls not in ALL_CLASSES:
        raise InputError(f"synthetic object class {cls!r} unknown; use one of {ALL_CLASSES}")
    l, w, h = (float(v) for v in size)
    if min(l, w, h) <= 0:
        raise InputError(f"synthetic {cls}: size must be positive, got {tuple(size)}")
    hl, hw = l / 2, w / 2
    B = _Builder()
    paint = rng.uniform(0.05, 0.55)
    if cls in ("Car", "Van"):
        split = 0.58 * h if cls == "Car" else 0.5 * h
        B.box(-hl, hl, -hw, hw, min(0.18, split / 2), split, paint)  # body
        if cls == "Car":  # cabin: shorter, narrower, dark glass
            B.box(-0.325 * l, 0.225 * l, -0.44 * w, 0.44 * w, split, h, 0.6 * paint + 0.03)
        else:
            B.box(-hl, 0.3 * l, -0.48 * w, 0.48 * w, split, h, paint)
        r = min(0.31 if cls == "Car" else 0.33, split / 2)
        inset = min(0.8, 0.3 * l)
        for x in (hl - inset, -hl + inset):
            for s in (-1.0, 1.0):
                B.box(x - r, x + r, s * (hw - 0.22), s * (hw - 0.02), 0.0, 2 * r, 0.04)
    elif cls in ("Truck", "Tram"):
        if cls == "Tram":
            B.box(-hl, hl, -hw, hw, min(0.4, h / 4), h, paint)
        else:
            cab = min(2.3, 0.4 * l)
            B.box(hl - cab, hl, -hw, hw, 0.5, 0.82 * h, paint)  # cab
            B.box(-hl, hl - cab - 0.2, -hw, hw, 1.1, h, rng.uniform(0.2, 0.6))  # cargo box
            B.box(-hl, hl, -0.45 * w, 0.45 * w, 0.5, 1.1, 0.1)  # chassis
        r = min(0.45, h / 6)
        for x in (hl - 1.2, -hl + 1.2, -hl + 2.6):
            if -hl + r <= x <= hl - r:
                for s in (-1.0, 1.0):
                    B.box(x - r, x + r, s * (hw - 0.3), s * (hw - 0.02), 0.0, 2 * r, 0.04)
    elif cls in ("Pedestrian", "Person_sitting"):
        cloth = rng.uniform(0.15, 0.45)
        head = min(0.11, 0.12 * h)
        waist = 0.5 * h if cls == "Pedestrian" else 0.35 * h
        B.cylinder(0.0, 0.0, 0.28 * l, 0.36 * w, 0.0, waist, cloth)  # legs (or seat)
        B.cylinder(0.0, 0.0, 0.36 * l, 0.48 * w, waist, h - 2 * head, cloth)  # torso
        B.sphere(0.0, 0.0, h - head, head, 0.3)
    elif cls == "Cyclist":
        cloth = rng.uniform(0.15, 0.45)
        head = 0.11
        B.box(-hl, hl, -0.06, 0.06, 0.0, 0.95, 0.4, porosity=0.5)  # wheels and frame
        B.box(-0.15 * l, 0.1 * l, -0.35 * w, 0.35 * w, 0.45, 0.95, cloth)  # legs
        B.cylinder(-0.08 * l, 0.0, min(0.2, 0.12 * l), 0.42 * w, 0.95, h - 2 * head, cloth)
        B.sphere(0.0, 0.0, h - head, head, 0.3)
    elif cls == "Misc":
        B.box(-hl, hl, -hw, hw, 0.0, h, paint)
    elif cls == "Wall":
        B.box(-hl, hl, -hw, hw, -sink, h, rng.uniform(0.2, 0.5))
    elif cls == "Pole":
        B.cylinder(0.0, 0.0, hl, hw, -sink, h, 0.35)
        if sign_side:
            B.box(-0.03, 0.03, sign_side * 0.1, sign_side * 0.7, h - 0.9, h - 0.3, 0.92)
    elif cls == "Tree":
        leaf = rng.uniform(0.3, 0.5)
        radius = 0.5 * min(l, w)
        crown_r = 0.8 * radius
        trunk_r = rng.uniform(0.12, 0.25)
        crown_z = h - crown_r
        B.cylinder(0.0, 0.0, trunk_r, trunk_r, -sink, crown_z, 0.3)
        B.sphere(0.0, 0.0, crown_z, crown_r, leaf, porosity=0.5, jitter=0.08)
        for _ in range(int(rng.integers(2, 4))):
            r = rng.uniform(0.4, 0.6) * radius
            ang = rng.uniform(-np.pi, np.pi)
            off = radius - r
            z = crown_z + rng.uniform(-0.3, 0.2) * crown_r
            B.sphere(off * np.cos(ang) * hl / radius, off * np.sin(ang) * hw / radius,
                     z, r, leaf, porosity=0.5, jitter=0.08)
    elif cls == "Bush":
        leaf = rng.uniform(0.3, 0.5)
        for _ in range(int(rng.integers(3, 7))):
            r = rng.uniform(0.35, 0.5) * min(l, w, 2 * h)
            x = rng.uniform(-hl + r, hl - r) if hl > r else 0.0
            y = rng.uniform(-hw + r, hw - r) if hw > r else 0.0
            B.sphere(x, y, max(h - r, 0.0) * rng.uniform(0.3, 1.0) - 0.2 * r, r, leaf,
                     porosity=0.35, jitter=0.05)
    return B.parts()
