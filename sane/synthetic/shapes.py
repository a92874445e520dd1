"""Ray intersection with the primitives objects are built of, vectorised over rays.

Each function takes the ray origin in the primitive's own frame (3,) and unit directions in that
frame (..., 3), and returns the distance to the first entry point (...), inf on a miss. A ray that
starts inside a primitive does not see it (the sensor is never inside an object).
"""

from __future__ import annotations

import numpy as np

BOX, CYLINDER, SPHERE = 0, 1, 2  # primitive kinds


def ray_box(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Axis-aligned box [-half, half] by the slab method."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-half - o) * inv
        t2 = (half - o) * inv
    t_near = np.minimum(t1, t2).max(axis=-1)
    t_far = np.maximum(t1, t2).min(axis=-1)
    hit = (t_near <= t_far) & (t_near > 0)
    return np.where(hit, t_near, np.inf)


def ray_cylinder(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Vertical elliptic cylinder, semi-axes half[0], half[1], z in [-half[2], half[2]]."""
    ox, oy = o[0] / half[0], o[1] / half[1]
    dx, dy = d[..., 0] / half[0], d[..., 1] / half[1]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - 1.0
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t0 = (-b - sq) / a
        t1 = (-b + sq) / a
        tz1 = (-half[2] - o[2]) / d[..., 2]
        tz2 = (half[2] - o[2]) / d[..., 2]
    t_near = np.maximum(t0, np.minimum(tz1, tz2))
    t_far = np.minimum(t1, np.maximum(tz1, tz2))
    hit = (disc >= 0) & (a > 0) & (t_near <= t_far) & (t_near > 0)
    return np.where(hit, t_near, np.inf)


def ray_sphere(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Sphere of radius half[0] at the origin."""
    r = half[0]
    b = d @ o
    c = float(o @ o) - r * r
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (t > 0)
    return np.where(hit, t, np.inf)


INTERSECT = {BOX: ray_box, CYLINDER: ray_cylinder, SPHERE: ray_sphere}
