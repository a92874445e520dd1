"""Image click: a pixel in a camera image becomes the 3D click of the point-cloud one-click.

A person sees an object better in the camera image than in a sparse point cloud, but the engine
boxes points. So the pixel's ray (``sane.camera.Camera.pixel_ray``) is turned into the click a
person would have made in the points: the first object-like thing the ray meets.

``seed_from_ray`` takes the foreground points inside a thin cone around the ray (its half-angle
is what ``ray_pixels`` pixels subtend at the camera's focal length: the click's slack in the
image), keeps those standing higher above the ground than ``grow_min_height`` (the height that
carries one-click's growing: road, kerbs and grass are no object), sorts them by depth along the
ray and splits them where the depth jumps by more than a gap (wider far away, where scan lines
are apart). The first run with a few points is what the pixel shows, nearer objects hiding the
farther ones. The cone starts thin (a click on the sliver of a car that shows beside a nearer
one must not catch the nearer one's edge) and widens a few times while it finds nothing: a pixel
between scan rings, a sparse far object.

The seed is the run's point nearest the ray's axis: the points the clicked pixel actually shows.
(The run's median was tried as well: on KITTI object frames both gave the same box as a rule, and
the nearest point never strays onto a neighbouring object the cone grazes; see the report of the
image-click issue.) ``image_click`` then calls ``one_click`` at the seed.
"""

from __future__ import annotations

import time

import numpy as np

from sane.boxes import points_in_box
from sane.camera import NEAR
from sane.errors import InputError
from sane.oneclick.click import OneClickResult, one_click
from sane.oneclick.context import FrameContext
from sane.oneclick.params import OneClickParams

NO_POINTS_ON_RAY = "no_points_on_ray"


def _check(prm: OneClickParams) -> None:
    if not (prm.ray_pixels > 0 and prm.ray_half_angle_deg > 0 and prm.ray_gap > 0
            and prm.ray_gap_per_metre >= 0):
        raise InputError("ray_pixels, ray_half_angle_deg and ray_gap must be positive, "
                         "ray_gap_per_metre not negative")
    if prm.ray_min_points < 1 or prm.ray_widen < 0:
        raise InputError("ray_min_points must be at least 1, ray_widen not negative")


def _unit_ray(origin, direction) -> tuple[np.ndarray, np.ndarray]:
    try:
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        d = np.asarray(direction, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InputError("the ray needs a (3,) origin and a (3,) direction") from None
    n = float(np.linalg.norm(d))
    if not (np.all(np.isfinite(o)) and np.isfinite(n) and n > 0):
        raise InputError("the ray's origin and direction must be finite, the direction non-zero")
    return o, d / n


def half_angle(prm: OneClickParams, focal: float | None) -> float:
    """The cone's half-angle (radians): ``ray_pixels`` at ``focal`` pixels, else the fixed angle."""
    if focal is not None and np.isfinite(focal) and focal > 0:
        return float(np.arctan(prm.ray_pixels / float(focal)))
    return float(np.deg2rad(prm.ray_half_angle_deg))


def _first_run(depth: np.ndarray, prm: OneClickParams) -> np.ndarray | None:
    """Positions (into ``depth``, sorted or not) of the nearest depth run holding at least
    ``ray_min_points`` points, or None."""
    order = np.argsort(depth, kind="stable")
    t = depth[order]
    gap = np.maximum(prm.ray_gap, prm.ray_gap_per_metre * t[:-1])
    cuts = np.flatnonzero(np.diff(t) > gap) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [t.size]])
    big = np.flatnonzero(ends - starts >= prm.ray_min_points)
    if big.size == 0:
        return None
    k = int(big[0])
    return order[starts[k]:ends[k]]


def ray_candidates(ctx: FrameContext, origin: np.ndarray, direction: np.ndarray, angle: float,
                   min_height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Foreground points (indices into ``ctx.fg_xyz``) inside the cone of half-angle ``angle``
    around the ray, in front of its origin and ``min_height`` above the ground; with their depth
    along the ray and their distance from its axis."""
    if ctx.fg_xyz.shape[0] == 0:
        empty = np.zeros(0)
        return np.zeros(0, dtype=np.int64), empty, empty
    rel = ctx.fg_xyz - origin
    depth = rel @ direction
    perp = np.sqrt(np.maximum((rel * rel).sum(axis=1) - depth * depth, 0.0))
    idx = np.flatnonzero((depth > NEAR) & (perp <= depth * np.tan(angle)))
    if idx.size:
        keep = ctx.ground.height_above(ctx.fg_xyz[idx]) >= min_height
        idx = idx[keep]
    return idx, depth[idx], perp[idx]


def seed_from_ray(ctx: FrameContext, origin, direction, params: OneClickParams | None = None,
                  focal: float | None = None) -> np.ndarray | None:
    """The (3,) point-cloud click for a ray ((3,) LiDAR-frame origin and direction), or None when
    no object-like points lie along it.

    ``focal``: the camera's focal length in pixels (``camera.projection[0, 0]``): the cone's
    half-angle is then what ``ray_pixels`` subtend; None: ``ray_half_angle_deg``. The cone widens
    ``ray_widen`` times (doubling) while it holds no run of ``ray_min_points`` points.
    """
    prm = params or OneClickParams()
    _check(prm)
    o, d = _unit_ray(origin, direction)
    angle = half_angle(prm, focal)
    for _ in range(int(prm.ray_widen) + 1):
        idx, depth, perp = ray_candidates(ctx, o, d, angle, prm.grow_min_height)
        run = _first_run(depth, prm) if idx.size else None
        if run is not None:
            # the point of the run the pixel shows best: the one nearest the axis, at its depth
            best = run[np.argmin(perp[run] / np.maximum(depth[run], NEAR))]
            return ctx.fg_xyz[idx[best]].astype(np.float64).copy()
        angle *= 2.0
    return None


def image_click(ctx: FrameContext, camera, u, v, params: OneClickParams | None = None,
                class_name: str | None = None) -> OneClickResult:
    """The one-click box of what pixel (u, v) of ``camera`` (a ``sane.camera.Camera``) shows.

    Same result as ``one_click``; ``diagnostics`` adds ``click`` (the 3D seed, or None),
    ``pixel`` and ``camera``. ok=False with reason ``no_points_on_ray`` when the pixel shows no
    object-like points (sky, road, a pixel beyond every return), and with a sentence when the
    pixel lies outside the image. ``class_name`` as in ``one_click``.
    """
    t0 = time.perf_counter()
    prm = params or OneClickParams()
    try:
        uv = np.array([float(u), float(v)])
    except (TypeError, ValueError):
        uv = np.array([np.nan, np.nan])
    where = {"pixel": [float(x) for x in uv], "camera": getattr(camera, "name", ""), "click": None}
    if not np.all(np.isfinite(uv)) or not (0 <= uv[0] < camera.width and 0 <= uv[1] < camera.height):
        return _failed(f"the pixel {where['pixel']} is outside the {camera.width}x{camera.height} image",
                       t0, where)
    origin, direction = camera.pixel_ray(uv[0], uv[1])
    seed = seed_from_ray(ctx, origin, direction, prm, focal=float(camera.projection[0, 0]))
    if seed is None:
        where["detail"] = "no object-like points (above the ground) along the pixel's ray"
        return _failed(NO_POINTS_ON_RAY, t0, where)
    result = one_click(ctx, seed, prm, class_name=class_name)
    where["click"] = [float(x) for x in seed]
    result.diagnostics.update(where)
    result.diagnostics["image_ms"] = (time.perf_counter() - t0) * 1000.0
    return result


def aim_pixel(ctx: FrameContext, camera, box, params: OneClickParams | None = None,
              margin: float = 0.3, tries: int = 24) -> np.ndarray | None:
    """Where a person who sees ``box`` ((7,)) in the image clicks: (2,) pixel, or None when no
    pixel shows it.

    The projected centre when its ray meets the box first; an object partly hidden behind a
    nearer one shows elsewhere, so else the projection of the box's own points (foreground above
    the ground, within ``margin``) nearest the centre in the image whose ray meets the box first
    (``tries`` of them, nearest first, spread over all: points by the edge of what hides it have
    the nearer object in their cone). A simulation of the person's eye for the benchmarks: the
    image shows them what is in front, the first depth run along the ray shows it to us.
    """
    prm = params or OneClickParams()
    b = np.asarray(box, dtype=np.float64).reshape(7)
    focal = float(camera.projection[0, 0])
    (centre,), (depth,) = camera.project_points(b[None, :3])
    inside = points_in_box(ctx.fg_xyz, b, margin) if ctx.fg_xyz.shape[0] else np.zeros(0, dtype=bool)
    idx = np.flatnonzero(inside)
    if idx.size:
        idx = idx[ctx.ground.height_above(ctx.fg_xyz[idx]) >= prm.grow_min_height]
        idx = idx[camera.visible_points(ctx.fg_xyz[idx])]
    uv = camera.project_points(ctx.fg_xyz[idx])[0] if idx.size else np.zeros((0, 2))
    candidates = [] if not (depth > NEAR and np.all(np.isfinite(centre))) else [centre]
    if uv.shape[0] and np.all(np.isfinite(centre)):
        order = np.argsort(((uv - centre) ** 2).sum(axis=1))
        order = order[::max(1, -(-order.size // tries))]  # spread over the whole visible part
        candidates += list(uv[order])
    for pixel in candidates:
        if not (0 <= pixel[0] < camera.width and 0 <= pixel[1] < camera.height):
            continue
        origin, direction = camera.pixel_ray(pixel[0], pixel[1])
        seed = seed_from_ray(ctx, origin, direction, prm, focal=focal)
        if seed is not None and points_in_box(seed[None], b, margin)[0]:
            return np.asarray(pixel, dtype=np.float64)
    return None


def _failed(reason: str, t0: float, diag: dict) -> OneClickResult:
    diag["ms"] = (time.perf_counter() - t0) * 1000.0
    return OneClickResult(False, reason, None, None, np.zeros(0, dtype=np.int64), diag)
