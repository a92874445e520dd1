"""Planes through points: a RANSAC fit and a plane's height. Used by the ground map (local fits
where no height map exists) and by the sensor profile (the road under the sensor); a leaf module so
both can use it without importing each other."""

from __future__ import annotations

import numpy as np

from sane.errors import InputError


def fit_plane_ransac(xyz, iterations: int = 60, tol: float = 0.08, rng=None):
    """RANSAC plane a*x + b*y + c*z + d = 0 (c > 0, unit normal) through (N, 3) points.

    Returns (plane (4,), inlier mask) or (None, empty mask) with fewer than 3 points. The best
    hypothesis is refined by least squares on its inliers.
    """
    p = np.asarray(xyz, dtype=np.float64)[:, :3]
    n = p.shape[0]
    if n < 3:
        return None, np.zeros(n, dtype=bool)
    rng = np.random.default_rng(0) if rng is None else rng
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, cc = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    normals = np.cross(b - a, cc - a)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        return None, np.zeros(n, dtype=bool)
    normals = normals[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", normals, a[ok])
    dist = np.abs(p @ normals.T + d)  # (N, K)
    score = (dist < tol).sum(axis=0)
    best = int(np.argmax(score))
    inliers = dist[:, best] < tol
    q = p[inliers]
    centroid = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - centroid, full_matrices=False)
    normal = vt[-1]
    if normal[2] < 0:
        normal = -normal
    plane = np.concatenate([normal, [-normal @ centroid]])
    inliers = np.abs(p @ plane[:3] + plane[3]) < tol
    return plane, inliers


def plane_height_at(plane, xy) -> np.ndarray:
    """z of a plane (a, b, c, d) above each (x, y)."""
    a, b, c, d = np.asarray(plane, dtype=np.float64)
    q = np.asarray(xy, dtype=np.float64)
    if abs(c) < 1e-6:
        raise InputError("a vertical plane has no height")
    return -(a * q[..., 0] + b * q[..., 1] + d) / c
