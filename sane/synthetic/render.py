"""Ray casting one sweep: nearest hit over the ground and every primitive, then sensor effects.

Rays are cast in the world frame from the sensor's position. Every primitive is first culled to
the rectangle of the ray grid (beams x azimuth columns) that can possibly see it, from its
azimuth and elevation extent seen from the sensor, so each primitive costs only the rays that
point at it; the nearest hit over the ground and all primitives wins, which gives real occlusion.
Sensor effects follow: Gaussian range noise (plus foliage depth jitter), random dropout and
reflectance per surface with noise, rounded to 0.01 like KITTI's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sane.boxes import points_in_box, transform_boxes
from sane.scene import Labels
from sane.synthetic.shapes import BOX, INTERSECT
from sane.synthetic.world import World

GROUND = -1  # object_index of ground returns


@dataclass
class Sweep:
    """One rendered frame: points in its LiDAR frame and, per point, the object that returned it."""

    points: np.ndarray  # (N, 4) float32 x, y, z, intensity
    object_index: np.ndarray  # (N,) int64: index into world.objects, GROUND (-1) for the ground
    pose: np.ndarray  # (4, 4) world_from_lidar
    timestamp: float


def frame_rng(world: World, k: int) -> np.random.Generator:
    """The sensor-noise generator of frame k: the same (seed, k) always gives the same sweep."""
    return np.random.default_rng([int(world.config.seed), int(k), 0x11DA])


def _cull(world: World, origin: np.ndarray, centre: np.ndarray, yaw: np.ndarray):
    """Per primitive: azimuth interval (world, radians), elevation interval, nearest distance."""
    p = world.parts
    half = p.half
    dx, dy = centre[:, 0] - origin[0], centre[:, 1] - origin[1]
    d = np.hypot(dx, dy)
    az = np.arctan2(dy, dx)
    rho = np.maximum(half[:, 0], half[:, 1])
    is_box = p.kind == BOX
    # round shapes: tangent half-angle
    with np.errstate(invalid="ignore", divide="ignore"):
        half_angle = np.where(d > rho, np.arcsin(np.minimum(rho / d, 1.0)), np.pi)
    az_lo, az_hi = az - half_angle, az + half_angle
    d_min = np.maximum(d - rho, 0.0)
    d_max = d + rho
    if is_box.any():
        b = np.flatnonzero(is_box)
        c, s = np.cos(yaw[b]), np.sin(yaw[b])
        hx, hy = half[b, 0], half[b, 1]
        sx = np.array([1, 1, -1, -1])[None, :]
        sy = np.array([1, -1, -1, 1])[None, :]
        cx = dx[b, None] + (hx[:, None] * sx) * c[:, None] - (hy[:, None] * sy) * s[:, None]
        cy = dy[b, None] + (hx[:, None] * sx) * s[:, None] + (hy[:, None] * sy) * c[:, None]
        rel = np.mod(np.arctan2(cy, cx) - az[b, None] + np.pi, 2 * np.pi) - np.pi
        # sensor in the box frame, and its distance to the footprint rectangle
        qx = -(dx[b] * c + dy[b] * s)
        qy = -(-dx[b] * s + dy[b] * c)
        ex = np.maximum(np.abs(qx) - hx, 0.0)
        ey = np.maximum(np.abs(qy) - hy, 0.0)
        dm = np.hypot(ex, ey)
        inside = dm <= 0.0
        az_lo[b] = np.where(inside, az[b] - np.pi, az[b] + rel.min(axis=1))
        az_hi[b] = np.where(inside, az[b] + np.pi, az[b] + rel.max(axis=1))
        d_min[b] = dm
        d_max[b] = np.hypot(cx, cy).max(axis=1)
    dz_lo = centre[:, 2] - half[:, 2] - origin[2]
    dz_hi = centre[:, 2] + half[:, 2] - origin[2]
    el_lo = np.arctan2(dz_lo, np.where(dz_lo < 0, d_min, d_max))
    el_hi = np.arctan2(dz_hi, np.where(dz_hi > 0, d_min, d_max))
    return az_lo, az_hi, el_lo, el_hi, d_min


def _ground_intensity(world: World, xy: np.ndarray) -> np.ndarray:
    """Reflectance of the ground: asphalt, lane markings, sidewalk, terrain."""
    if not world.config.road:
        return np.full(xy.shape[0], 0.22)
    v = xy[:, 1] - world.road_y
    av = np.abs(v)
    out = np.where(av < 10.7, 0.2, np.where(av < 15.0, 0.32, 0.38))
    width = 0.075
    solid = (av < width) | (np.abs(av - 7.0) < width)
    dashed = (np.abs(av - 3.5) < width) & (np.mod(xy[:, 0], 9.0) < 3.0)
    return np.where(solid | dashed, 0.7, out)


def render(world: World, k: int) -> Sweep:
    """Ray-cast frame k of the world."""
    cfg = world.config
    grid = world.grid
    rng = frame_rng(world, k)
    pose = world.poses[k]
    origin = pose[:3, 3]
    ego_yaw = float(world.ego_yaw[k])
    t_max = float(cfg.max_range)
    nb, nc = grid.dirs.shape[:2]
    ce, se = np.cos(ego_yaw), np.sin(ego_yaw)
    ds = grid.dirs
    dirs_w = np.stack([ce * ds[..., 0] - se * ds[..., 1], se * ds[..., 0] + ce * ds[..., 1],
                       ds[..., 2]], axis=-1)

    best = world.ground.intersect(origin, dirs_w.reshape(-1, 3), t_max).reshape(nb, nc)
    surface = np.where(np.isfinite(best), 0, -1).astype(np.int64)  # 0 ground, p + 1 primitive p

    p = world.parts
    if len(p):
        xy, zb, yaw_o = world.object_state(k)
        po = world.part_obj
        c, s = np.cos(yaw_o[po]), np.sin(yaw_o[po])
        lx, ly, lz = p.centre[:, 0], p.centre[:, 1], p.centre[:, 2]
        centre = np.column_stack([xy[po, 0] + c * lx - s * ly, xy[po, 1] + s * lx + c * ly,
                                  zb[po] + lz])
        yaw_p = yaw_o[po]
        az_lo, az_hi, el_lo, el_hi, d_min = _cull(world, origin, centre, yaw_p)
        for i in np.flatnonzero(d_min < t_max):
            rows = grid.beams(el_lo[i] - 1e-9, el_hi[i] + 1e-9)
            if rows.stop <= rows.start:
                continue
            cols = grid.columns(az_lo[i] - ego_yaw, az_hi[i] - ego_yaw)
            # rays in the primitive's frame: rotate the sensor-frame rays by (ego yaw - its yaw)
            rel = ego_yaw - yaw_p[i]
            cr, sr = np.cos(rel), np.sin(rel)
            d = ds[rows][:, cols]
            d_loc = np.stack([cr * d[..., 0] - sr * d[..., 1], sr * d[..., 0] + cr * d[..., 1],
                              d[..., 2]], axis=-1)
            q = origin - centre[i]
            cy, sy = np.cos(yaw_p[i]), np.sin(yaw_p[i])
            o_loc = np.array([cy * q[0] + sy * q[1], -sy * q[0] + cy * q[1], q[2]])
            t = INTERSECT[int(p.kind[i])](o_loc, d_loc, p.half[i])
            if p.porosity[i] > 0:
                t[rng.random(t.shape) < p.porosity[i]] = np.inf
            sub = best[rows][:, cols]
            closer = t < sub
            if closer.any():
                best[rows, cols] = np.where(closer, t, sub)
                surface[rows, cols] = np.where(closer, i + 1, surface[rows][:, cols])

    flat = np.flatnonzero(best.reshape(-1) <= t_max)
    t = best.reshape(-1)[flat]
    sid = surface.reshape(-1)[flat]
    is_part = sid > 0
    pid = np.where(is_part, sid - 1, 0)
    jitter = np.where(is_part, p.jitter[pid] if len(p) else 0.0, 0.0)
    sigma = np.sqrt(float(cfg.noise) ** 2 + jitter**2)
    r = t + sigma * rng.standard_normal(t.size)
    keep = (rng.random(t.size) >= float(cfg.dropout)) & (r > 0)
    flat, t, r, is_part, pid = flat[keep], t[keep], r[keep], is_part[keep], pid[keep]

    d_s = ds.reshape(-1, 3)[flat]
    xyz = d_s * r[:, None]
    hit_w = origin[:2] + dirs_w.reshape(-1, 3)[flat, :2] * t[:, None]
    base = _ground_intensity(world, hit_w)
    if len(p):
        base = np.where(is_part, p.intensity[pid], base)
    inten = base + float(cfg.intensity_noise) * rng.standard_normal(base.size)
    inten = np.round(np.clip(inten, 0.0, 1.0), 2)
    points = np.column_stack([xyz, inten]).astype(np.float32)
    obj = np.where(is_part, world.part_obj[pid] if len(p) else 0, GROUND).astype(np.int64)
    return Sweep(points, obj, pose.copy(), float(world.times[k]))


def labels(world: World, k: int, sweep: Sweep) -> Labels:
    """Reference boxes of frame k in its LiDAR frame: every labelled object with at least
    ``min_label_points`` of its own returns inside its box, in track-id order.

    attrs: ``num_points`` (its returns inside the box), ``velocity`` ((M, 2) ground velocity in this
    frame's LiDAR axes, m/s)."""
    cfg = world.config
    objs = world.objects
    lab = [i for i, o in enumerate(objs) if o.labelled]
    if not lab:
        return Labels.empty()
    pose = sweep.pose
    boxes = transform_boxes(world.world_boxes(k)[lab], np.linalg.inv(pose))
    order = np.argsort(sweep.object_index, kind="stable")
    sorted_idx = sweep.object_index[order]
    starts = np.searchsorted(sorted_idx, lab, side="left")
    stops = np.searchsorted(sorted_idx, lab, side="right")
    counts = np.zeros(len(lab), dtype=np.int64)
    for j in np.flatnonzero(stops > starts):
        pts = sweep.points[order[starts[j]:stops[j]]]
        counts[j] = int(points_in_box(pts, boxes[j]).sum())
    keep = np.flatnonzero(counts >= max(1, int(cfg.min_label_points)))
    yaw = float(world.ego_yaw[k])
    c, s = np.cos(yaw), np.sin(yaw)
    vel_w = np.array([objs[lab[j]].velocity for j in keep]).reshape(-1, 2)
    vel = np.column_stack([c * vel_w[:, 0] + s * vel_w[:, 1], -s * vel_w[:, 0] + c * vel_w[:, 1]])
    return Labels(
        boxes=boxes[keep],
        classes=[objs[lab[j]].cls for j in keep],
        track_ids=np.array([objs[lab[j]].track_id for j in keep], dtype=np.int64),
        attrs={"num_points": counts[keep], "velocity": vel},
    )
