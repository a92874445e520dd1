"""Training samples: frames with per-point targets and loss weights, augmentation, batching.

Targets and Algorithm 1's weights are computed once per frame on the original points; the
augmentations (rotation about z, mirror, scaling, point dropout) move points and boxes together,
so they leave both unchanged and only select / transform points. The network is fed a crop of
the range image around camera 2's field of view (the only labelled part): a quarter of the
image, a quarter of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from sane.segmentation.features import local_ground, point_features, project, range_image
from sane.segmentation.targets import IGNORE, point_targets
from sane.segmentation.weights import DEFAULT_PARAMS, denoise_weights

DEFAULT_COLS = 1024  # range-image width of a full turn
RANGE_REF = 0.0  # metres, see range_weight; off by default: tried at 10 m, no reliable gain
RANGE_WEIGHT_MAX = 16.0
CROP_COLS = 320  # training crop: camera 2 spans ~82 deg = ~233 columns, plus context


@dataclass
class Sample:
    """One frame ready for training: (N, 4) points, (N,) targets and (N,) loss weights."""

    points: np.ndarray
    targets: np.ndarray
    weights: np.ndarray
    name: str = ""
    ground: np.ndarray | None = None  # (N,) local ground z of the original points

    @property
    def labelled(self) -> int:
        return int(np.count_nonzero(self.targets != IGNORE))


def make_sample(frame, loss: str = "denoise", params: dict | None = None, use_calib: bool = True) -> Sample:
    """A Sample from a sane.scene.Frame; ``loss`` 'ce' gives unit weights, 'denoise' Algorithm 1's."""
    pts = np.ascontiguousarray(frame.points[:, :4], dtype=np.float32)
    lab = frame.labels
    calib = frame.calib if use_calib else None
    ground = local_ground(pts)
    targets = point_targets(pts, lab.boxes, lab.classes, calib, getattr(lab, "dontcare", None),
                            ground=ground)
    if loss == "denoise":
        p = dict(DEFAULT_PARAMS, **(params or {}))
        weights = denoise_weights(pts, lab.boxes, p["nO"], p["nW"], p["w"], p["zO"])
    elif loss == "ce":
        weights = np.ones(pts.shape[0], dtype=np.float32)
    else:
        raise ValueError(f"loss must be 'ce' or 'denoise', got {loss!r}")
    return Sample(pts, targets.astype(np.int64), weights, f"{frame.scene_id}/{frame.frame_id}", ground)


def range_weight(points: np.ndarray, ref: float = RANGE_REF, cap: float = RANGE_WEIGHT_MAX) -> np.ndarray:
    """(N,) loss multiplier (range / ref)^2 in [1, cap]. A scanner's point density falls with the
    square of the range, so a car at 40 m brings 16 times fewer points than at 10 m; without this
    the loss is ruled by near objects and far ones come out as background. ``ref`` <= 0: ones.
    Measured at ref = 10 m (held out, trained on KITTI object, scored on tracking): foreground IoU
    ce 0.711 -> 0.713, denoise 0.576 -> 0.655, one-click recall 0.79 -> 0.74 and 0.70 -> 0.65,
    within the run-to-run spread, and the far van the models miss stayed missed; so it is off."""
    if ref <= 0:
        return np.ones(points.shape[0], dtype=np.float32)
    r2 = (points[:, 0].astype(np.float64) ** 2 + points[:, 1].astype(np.float64) ** 2) / ref**2
    return np.clip(r2, 1.0, cap).astype(np.float32)


@dataclass
class Augment:
    rotation: float = np.pi  # uniform yaw in [-rotation, rotation]
    flip: bool = True  # mirror y -> -y with probability 1/2
    scale: tuple[float, float] = (0.95, 1.05)
    dropout: tuple[float, float] = (0.0, 0.3)  # share of points dropped, uniform in this range
    intensity_jitter: float = 0.03
    intensity_scale: tuple[float, float] = (0.8, 1.2)  # sensors and surfaces differ in reflectance
    z_shift: float = 0.1  # metres (Gaussian sigma): sensor heights differ from car to car


def augment(sample: Sample, rng: np.random.Generator, aug: Augment):
    """Augmented (K, 4) points, the (K,) indices of the kept original points, and the yaw, scale
    and z shift used."""
    n = sample.points.shape[0]
    drop = rng.uniform(*aug.dropout) if aug.dropout[1] > 0 else 0.0
    keep = np.flatnonzero(rng.random(n) >= drop)
    p = sample.points[keep].copy()
    yaw = float(rng.uniform(-aug.rotation, aug.rotation)) if aug.rotation > 0 else 0.0
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    p[:, 0], p[:, 1] = c * x - s * y, s * x + c * y
    if aug.flip and rng.random() < 0.5:
        p[:, 1] = -p[:, 1]
        yaw = -yaw
    scale = float(rng.uniform(*aug.scale))
    p[:, :3] *= np.float32(scale)
    gain = rng.uniform(*aug.intensity_scale)
    noise = rng.normal(0, aug.intensity_jitter, p.shape[0]) if aug.intensity_jitter > 0 else 0.0
    p[:, 3] = np.clip(p[:, 3] * gain + noise, 0, 1)
    shift = float(rng.normal(0, aug.z_shift)) if aug.z_shift > 0 else 0.0
    p[:, 2] += np.float32(shift)
    return p, keep, yaw, scale, shift


@dataclass
class Encoded:
    """The network's input for one frame (or crop), all as numpy arrays."""

    image: np.ndarray  # (C, rows, cols)
    pixel: np.ndarray  # (K,) flat pixel of each encoded point
    feats: np.ndarray  # (K, C) point features
    behind: np.ndarray  # (K,) metres behind the pixel's kept point
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,) into the input


def azimuth_column(points: np.ndarray, cols: int) -> np.ndarray:
    """(N,) range-image column of each point (as ``features.project`` computes it)."""
    az = np.arctan2(points[:, 1], points[:, 0]).astype(np.float64)
    return np.floor((0.5 - az / (2 * np.pi)) * cols).astype(np.int64) % cols


def encode(points: np.ndarray, cols: int = DEFAULT_COLS, crop: tuple[int, int] | None = None,
           subset: np.ndarray | None = None, ground: np.ndarray | None = None) -> Encoded:
    """Features, range image and per-point gather indices. ``crop`` = (first column, width) keeps
    that column band (wrapping around) and works on its points only; ``subset`` limits the
    encoded points (the image still uses them all); ``ground`` is the points' local ground z
    when already known."""
    n = points.shape[0]
    wanted = np.zeros(n, dtype=bool)
    wanted[np.arange(n) if subset is None else np.asarray(subset)] = True
    if crop is not None:
        c0, width = crop
        band = np.flatnonzero((azimuth_column(points, cols) - c0) % cols < width)
        points = points[band]
        ground = None if ground is None else ground[band]
        wanted = wanted[band]
    else:
        band = None
    if ground is None:
        ground = local_ground(points)
    feats = point_features(points, ground)
    proj = project(points, cols)
    rng = np.sqrt((points[:, :3].astype(np.float64) ** 2).sum(axis=1))
    keeper_range = np.zeros(proj.rows * proj.cols)
    keeper_range[proj.keeper_pixel] = rng[proj.keeper]
    behind = (rng - keeper_range[proj.pixel]).astype(np.float32)
    img = range_image(feats, proj)
    idx = np.flatnonzero(wanted)
    if crop is not None:
        img = np.roll(img, -c0, axis=2)[:, :, :width]
        col = (proj.col[idx] - c0) % cols
        pixel = proj.row[idx] * width + col
        orig = band[idx]
    else:
        pixel = proj.pixel[idx]
        orig = idx
    return Encoded(np.ascontiguousarray(img), pixel.astype(np.int64), feats[idx], behind[idx], orig)


def fov_crop(yaw: float, cols: int, width: int, rng: np.random.Generator | None = None) -> tuple[int, int]:
    """The crop that holds camera 2's field of view (straight ahead before rotating by ``yaw``)."""
    centre = (0.5 - yaw / (2 * np.pi)) * cols
    jitter = 0 if rng is None else int(rng.integers(-(width // 10), width // 10 + 1))
    return int(round(centre - width / 2)) % cols + jitter, width


def training_batch(samples, rng: np.random.Generator, aug: Augment, cols: int = DEFAULT_COLS,
                   crop_cols: int = CROP_COLS, max_points: int = 60000, random_crop=None,
                   range_ref: float = RANGE_REF):
    """Tensors for one optimisation step over ``samples`` (a list of Sample). ``random_crop[i]``
    crops item i at a random azimuth (frames labelled all around) instead of camera 2's view."""
    imgs, batch, pixel, feats, behind, targets, weights = [], [], [], [], [], [], []
    for b, s in enumerate(samples):
        pts, keep, yaw, scale, shift = augment(s, rng, aug)
        # the ground moves with the points: scaling about the sensor scales its height too
        ground = None if s.ground is None else s.ground[keep] * np.float32(scale) + np.float32(shift)
        t = s.targets[keep]
        labelled = np.flatnonzero(t != IGNORE)
        if labelled.size > max_points:
            labelled = rng.choice(labelled, max_points, replace=False)
        if random_crop is not None and random_crop[b]:
            # labelled all around: half the crops centre on an object, half anywhere
            fg = np.flatnonzero(t > 0)
            if fg.size and rng.random() < 0.5:
                centre = int(azimuth_column(pts[fg[int(rng.integers(fg.size))]][None], cols)[0])
                c0 = (centre - crop_cols // 2 + int(rng.integers(-crop_cols // 4, crop_cols // 4 + 1))) % cols
            else:
                c0 = int(rng.integers(cols))
            width = crop_cols
        else:
            c0, width = fov_crop(yaw, cols, crop_cols, rng)
        enc = encode(pts, cols, crop=(c0 % cols, width), subset=labelled, ground=ground)
        imgs.append(enc.image)
        batch.append(np.full(enc.index.size, b, dtype=np.int64))
        pixel.append(enc.pixel)
        feats.append(enc.feats)
        behind.append(enc.behind)
        targets.append(t[enc.index])
        weights.append(s.weights[keep][enc.index] * range_weight(pts[enc.index], range_ref))
    return {
        "img": torch.from_numpy(np.stack(imgs)),
        "batch": torch.from_numpy(np.concatenate(batch)),
        "pixel": torch.from_numpy(np.concatenate(pixel)),
        "point_feat": torch.from_numpy(np.concatenate(feats)),
        "behind": torch.from_numpy(np.concatenate(behind)),
        "targets": torch.from_numpy(np.concatenate(targets)),
        "weights": torch.from_numpy(np.concatenate(weights)),
    }
