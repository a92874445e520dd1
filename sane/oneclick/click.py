"""``one_click``: from one clicked point to a 3D box, in milliseconds, on a prepared FrameContext.

Steps: check the click; seed with the foreground near it; grow every seed group and keep the one
that is large and near (a lone point seen through a window does not win over the car body); when
that group is tiny, snap to the group whose face crosses the click's line of sight; grow a
vehicle piece shorter than any car again at a wider radius (a dark car in pieces); split a
cluster larger than any plausible object by cutting it with a smaller radius (two parked cars, a
car against a hedge), and a group of people by their heads (apart, or touching: their height
profile, see ``people``); drop a pole from a person; fit the box (see ``fit``; ``heading`` picks
its front); add the pieces lying where the fitted object may hide (a sparse far car falls apart)
and fit again. The annotator's class, when the tool passes it, sets the size the cluster is split
to and the box's class. Every bad click ends in ``ok=False`` with a reason, never in an exception
or a garbage box.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from sane.oneclick.context import FrameContext
from sane.oneclick.fit import fit_cluster, guess_class, thin_bev, top_band_span
from sane.oneclick.grow import dbscan_components, grow_components, growth_radius, split_components
from sane.oneclick.localground import local_ground
from sane.oneclick.lshape import fit_rectangle, rectangle_at
from sane.oneclick.params import SIZE_PRIORS, OneClickParams
from sane.oneclick.people import pole_mask, split_people_profile
from sane.oneclick.structure import drop_far_sheet
from sane.scene import PEDESTRIAN_CLASSES, VEHICLE_CLASSES
from sane.segmentation.base import CYCLIST, PEDESTRIAN, VEHICLE

NO_OBJECT = "no object here"
FRAME_MARGIN = 2.0  # metres beyond the frame's points a click is still "in" the frame
SHAPE_POINTS = 200  # points the quick size check of a cluster looks at
MAX_CLUSTER_VOXELS = 4000  # a near truck shows ~2500 voxels; past this the growing walks a wall


@dataclass
class OneClickResult:
    ok: bool
    reason: str  # "" when ok
    box: np.ndarray | None  # (7,) [x, y, z, l, w, h, yaw]
    class_name: str | None  # a KITTI class name, or None
    indices: np.ndarray  # (K,) the cluster's points, indices into the frame's points
    diagnostics: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready form (the platform returns it to the browser)."""
        return {
            "ok": self.ok,
            "reason": self.reason,
            "box": None if self.box is None else [float(v) for v in self.box],
            "class_name": self.class_name,
            "indices": [int(i) for i in self.indices],
            "diagnostics": self.diagnostics,
        }


def _fail(reason: str, t0: float, **diag) -> OneClickResult:
    diag["ms"] = (time.perf_counter() - t0) * 1000.0
    return OneClickResult(False, reason, None, None, np.zeros(0, dtype=np.int64), diag)


def _parse_click(click) -> np.ndarray | None:
    try:
        c = np.asarray(click, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if c.size < 3:
        return None
    c = c[:3]
    return c if np.all(np.isfinite(c)) else None


def _segmenter_class(ctx: FrameContext, fg_points: np.ndarray) -> str | None:
    """Majority class of the cluster when the segmenter labels classes (learned segmenters)."""
    ids = ctx.segmentation.class_ids[ctx.fg_index[fg_points]]
    ids = ids[ids > 0]
    if ids.size < max(3, 0.3 * fg_points.size):
        return None
    top = int(np.bincount(ids.astype(np.int64)).argmax())
    return {VEHICLE: "vehicle", PEDESTRIAN: "Pedestrian", CYCLIST: "Cyclist"}.get(top)


def _pick(ctx: FrameContext, comps, click: np.ndarray, decay: float):
    """The component that is large and near: size * exp(-distance / decay)."""
    best, best_score = None, -1.0
    for comp in comps:
        n = ctx.vox_start[comp + 1] - ctx.vox_start[comp]
        d = np.sqrt(((ctx.vox_centres[comp] - click) ** 2).sum(axis=1)).min()
        score = float(n.sum()) * np.exp(-d / decay)
        if score > best_score:
            best, best_score = comp, score
    return best


def _n_points(ctx: FrameContext, voxels: np.ndarray) -> int:
    return int((ctx.vox_start[voxels + 1] - ctx.vox_start[voxels]).sum())


def _snap(ctx: FrameContext, click: np.ndarray, prm: OneClickParams, radius, body):
    """The best group reaching within ``snap_radius`` of the click in bird's-eye view."""
    reach = np.hypot(prm.snap_radius, 2.0)  # the ball holds the bird's-eye disc up to 2 m up or down
    near = np.asarray(ctx.tree.query_ball_point(ctx.to_grow(click), reach), dtype=np.int64)
    if near.size == 0:
        return None
    d_xy = np.hypot(*(ctx.vox_centres[near, :2] - click[:2]).T)
    near = near[d_xy <= prm.snap_radius]
    if body is not None:
        near = near[body[near]]
    if near.size == 0:
        return None
    near = near[np.argsort(np.hypot(*(ctx.vox_centres[near, :2] - click[:2]).T))]
    comps = grow_components(ctx.tree, ctx.grow_xyz, radius, near, allowed=body, click_xy=click,
                            max_extent=prm.max_extent, max_size=MAX_CLUSTER_VOXELS)
    # A lone point near an object's centre is seen through it or over it, so the object's visible
    # face crosses the click's line of sight, in front of it: rank groups by size, discounted by
    # how far beside that line (and behind the click) they lie.
    sight = click[:2] / max(np.linalg.norm(click[:2]), 1e-6)
    side = np.array([-sight[1], sight[0]])
    best, best_score = None, -1.0
    for comp in comps:
        rel = ctx.vox_centres[comp, :2] - click[:2]
        lat, depth = rel @ side, rel @ sight
        gap = max(0.0, lat.min(), -lat.max())
        behind = max(0.0, depth.min())
        score = _n_points(ctx, comp) * np.exp(-gap / prm.seed_decay - behind / prm.snap_radius)
        if score > best_score:
            best, best_score = comp, score
    return best


def _shape(ctx: FrameContext, voxels: np.ndarray, prm: OneClickParams):
    """(extent of the quick footprint, top above ground, class guess) of a voxel cluster."""
    c = ctx.vox_centres[voxels]
    hag = ctx.vox_hag[voxels]
    body = c[hag >= prm.min_height_above_ground]
    if body.shape[0] < 3:
        body = c
    # a size check only: the smallest rectangle, on a few evenly spread points, on a coarse grid
    rect = fit_rectangle(thin_bev(body, SHAPE_POINTS, prm.fit_thin_cell)[:, :2], "area", 5.0)
    rect = rectangle_at(body[:, :2], rect.theta)
    top = float(hag.max())
    span = top_band_span(c, hag, rect.axes[int(np.argmax(rect.extent))])
    return rect, top, guess_class(rect.extent, top, span, prm)


def _too_big(extent, prior) -> bool:
    return max(extent) > prior.max_length or min(extent) > prior.max_width


def _oversize(rect, cls: str) -> bool:
    return _too_big(rect.extent, SIZE_PRIORS[cls])


def _merge_pieces(ctx: FrameContext, fg_pts: np.ndarray, fit, prm: OneClickParams,
                  cut: np.ndarray | None = None, sheet=None):
    """The cluster plus the foreground lying where the fitted object may hide (``fit.reach``):
    the pieces of a sparse, far or dark object that the growing radius did not bridge. None when
    there is nothing to add."""
    theta, lo, hi = fit.reach
    axes = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    centre = ((lo + hi) / 2.0) @ axes
    half_diag = float(np.hypot(*(hi - lo))) / 2.0
    z = ctx.fg_xyz[fg_pts, 2].mean()
    near = np.asarray(ctx.tree.query_ball_point(ctx.to_grow([centre[0], centre[1], z]),
                                                half_diag + 3.0), dtype=np.int64)
    if near.size == 0:
        return None
    local = ctx.vox_centres[near, :2] @ axes.T
    inside = np.all((local >= lo - MERGE_MARGIN) & (local <= hi + MERGE_MARGIN), axis=1)
    hag = ctx.vox_hag[near]
    inside &= (hag >= prm.grow_min_height) & (hag <= fit.top_above_ground + 0.3)
    voxels = near[inside]
    if cut is not None and cut.size:  # what a split cut away is another object, not a piece
        voxels = voxels[~np.isin(voxels, cut)]
    if voxels.size == 0:
        return None
    extra = ctx.voxel_points(voxels)
    if sheet is not None:  # the structure dropped from the cluster is no piece of the object
        nrm, c, tol = sheet
        extra = extra[np.abs(ctx.fg_xyz[extra, :2] @ nrm - c) > tol]
    merged = np.union1d(fg_pts, extra)
    # a stray point or two is no piece: it would only jolt the fit of a sparse cluster
    return merged if merged.size - fg_pts.size >= max(MERGE_MIN_POINTS, 0.1 * fg_pts.size) else None


MERGE_MARGIN = 0.15  # metres around the reach region a piece may stick out
MERGE_MIN_POINTS = 3  # fewer new points than this (or than a tenth of the cluster) are no piece
HEAD_MAX_SPAN = 0.6  # metres: a head-and-shoulders blob; a roof's scan line is longer


def _split_people(ctx: FrameContext, voxels: np.ndarray, click: np.ndarray) -> np.ndarray:
    """Keep the person whose head group is nearest the click, when the cluster's top band falls
    into several compact blobs (heads) and nothing else."""
    c = ctx.vox_centres[voxels]
    hag = ctx.vox_hag[voxels]
    top = hag.max()
    band = np.flatnonzero(hag >= top - 0.45)
    if band.size < 4:
        return voxels
    tree = cKDTree(c[band, :2])
    pairs = tree.query_pairs(0.3, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(band.size, band.size))
    n, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab, minlength=n)
    heads = [k for k in range(n) if sizes[k] >= 3]
    if len(heads) < 2:
        return voxels
    for k in heads:
        xy = c[band[lab == k], :2]
        if np.ptp(xy, axis=0).max() > HEAD_MAX_SPAN:
            return voxels  # a long top (roof, bicycle rider's arms and bar): not people
    centres = np.array([c[band[lab == k], :2].mean(axis=0) for k in heads])
    spread = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    if spread[np.triu_indices(len(heads), 1)].min() < 0.45:  # two blobs of one head
        return voxels
    owner = np.argmin(((c[:, None, :2] - centres[None]) ** 2).sum(axis=2), axis=1)
    mine = int(np.argmin(((centres - click[:2]) ** 2).sum(axis=1)))
    return voxels[owner == mine]


def _grow(ctx: FrameContext, click: np.ndarray, prm: OneClickParams, diag: dict, known: str | None = None):
    """Voxel cluster of the click (region growing), or None. ``known``: the class the user chose
    (a key of SIZE_PRIORS), which sets the size a cluster is split down to."""
    seeds = np.asarray(ctx.tree.query_ball_point(ctx.to_grow(click), prm.seed_radius), dtype=np.int64)
    if seeds.size == 0:
        return None
    body = ctx.vox_hag >= prm.grow_min_height
    if body[seeds].any():
        seeds = seeds[body[seeds]]
    else:  # a low object (or a click at its foot): let everything carry the growing
        body = None
    seeds = seeds[np.argsort(((ctx.vox_centres[seeds] - click) ** 2).sum(axis=1))]
    per_metre = ctx.radius_per_metre(prm)
    radius = growth_radius(ctx.vox_range, prm.radius, per_metre, prm.max_radius)
    comps = grow_components(ctx.tree, ctx.grow_xyz, radius, seeds, allowed=body, click_xy=click,
                            max_extent=prm.max_extent, max_size=MAX_CLUSTER_VOXELS)
    diag["seed_groups"] = len(comps)
    cluster = _pick(ctx, comps, click, prm.seed_decay)
    if _n_points(ctx, cluster) < prm.snap_min_points:
        snapped = _snap(ctx, click, prm, radius, body)
        if snapped is not None and _n_points(ctx, snapped) > _n_points(ctx, cluster):
            cluster = snapped
            diag["snapped"] = True
    if not prm.split_oversize:
        return cluster
    rect, top, cls = _shape(ctx, cluster, prm)
    cls = known or cls
    whole = cluster
    # the radius the cluster was grown with, where the click is; each round cuts it again
    r = float(growth_radius(np.hypot(*click[:2]), prm.radius, per_metre, prm.max_radius))
    rounds = 0
    while _oversize(rect, cls) and r * prm.split_factor >= prm.min_split_radius:
        r *= prm.split_factor
        rounds += 1
        labels = split_components(ctx.grow_xyz[cluster], r)
        comps = [cluster[labels == lab] for lab in np.unique(labels)]
        in_reach = [c for c in comps if np.isin(c, seeds).any()] or comps
        smaller = _pick(ctx, in_reach, click, prm.seed_decay)
        if smaller.size < 3:
            break
        cluster = smaller
        rect, top, cls = _shape(ctx, cluster, prm)
        cls = known or cls
    diag["split_rounds"] = rounds
    # a group of people may look like a car by its footprint: their heads tell them apart
    person_sized = top <= 2.3 and max(rect.extent) <= 3.0
    people = ("Pedestrian",) if known else ("Pedestrian", "Cyclist", "Car")
    if prm.split_people and cls in people and person_sized:
        group = cluster
        cluster = _split_people(ctx, cluster, click)
        # heads that touch: the group's height profile parts them (not in the pieces of a cut
        # oversize cluster: those are fragments of something bigger, such as cars in a row)
        if cluster.size == group.size and rounds == 0:
            cluster = cluster[split_people_profile(ctx.vox_centres[cluster, :2], ctx.vox_hag[cluster], click)]
        # a handful of points shows no heads: the "people" of a sparse far fragment are noise
        if cluster.size < group.size and _n_points(ctx, cluster) < prm.snap_min_points:
            cluster = group
        diag["people_split"] = bool(cluster.size < group.size)
    diag["_cut"] = np.setdiff1d(whole, cluster)
    if rounds == 0 and not diag.get("people_split") and prm.complete_factor > 1.0:
        cluster = _complete_vehicle(ctx, cluster, (rect, top, cls), click, prm, body, r, diag)
    return cluster


def _complete_vehicle(ctx, cluster, shape, click, prm, body, r, diag):
    """A fragment of a vehicle (shorter than the class's smallest member) grown again at a wider
    radius; the wider cluster is kept when it is still one vehicle of that class's size. ``shape``:
    the cluster's (rect, top, class) as ``_grow`` last measured it (the user's class, if known)."""
    rect, top, cls = shape
    if cls not in SIZE_PRIORS or cls not in VEHICLE_CLASSES:
        return cluster
    prior = SIZE_PRIORS[cls]
    if max(rect.extent) >= prior.min_length:
        return cluster
    radii = np.full(ctx.grow_xyz.shape[0], min(r * prm.complete_factor, prm.complete_max_radius))
    comps = grow_components(ctx.tree, ctx.grow_xyz, radii, cluster, allowed=body, click_xy=click,
                            max_extent=prior.max_length, max_size=MAX_CLUSTER_VOXELS)
    wider = comps[0]
    gained = _n_points(ctx, wider) - _n_points(ctx, cluster)
    if gained < max(MERGE_MIN_POINTS, prm.complete_min_share * _n_points(ctx, cluster)):
        return cluster
    rect2, top2, cls2 = _shape(ctx, wider, prm)
    if _too_big(rect2.extent, prior) or top2 > top + prm.complete_top_margin or cls2 not in VEHICLE_CLASSES:
        return cluster
    diag["completed_voxels"] = int(wider.size - cluster.size)
    return wider


def _dbscan(ctx: FrameContext, click: np.ndarray, prm: OneClickParams, diag: dict):
    """Foreground point indices (into fg_xyz) of the click's local DBSCAN cluster, or None."""
    vox = np.asarray(ctx.tree.query_ball_point(ctx.to_grow(click), prm.max_extent), dtype=np.int64)
    pts = ctx.voxel_points(vox)
    if pts.size == 0:
        return None
    xyz = ctx.fg_xyz[pts]
    labels = dbscan_components(xyz[:, :2], prm.dbscan_eps, prm.dbscan_min_samples)
    d = np.sqrt(((xyz - click) ** 2).sum(axis=1))
    near = (d <= prm.seed_radius) & (labels >= 0)
    if not near.any():
        return None
    best, best_score = None, -1.0
    for lab in np.unique(labels[near]):
        members = labels == lab
        score = members.sum() * np.exp(-d[members].min() / prm.seed_decay)
        if score > best_score:
            best, best_score = lab, score
    diag["dbscan_clusters"] = int(labels.max() + 1)
    return pts[labels == best]


def _known_class(class_name) -> str | None:
    """The size-prior class of a user's class name (``Person_sitting`` is sized as a pedestrian),
    or None for no class, or one the engine has no size for (``Misc``, a project's own)."""
    if class_name is None:
        return None
    name = str(class_name)
    if name in PEDESTRIAN_CLASSES:
        return "Pedestrian"
    return name if name in SIZE_PRIORS else None


def one_click(context: FrameContext, click_xyz, params: OneClickParams | None = None,
              class_name: str | None = None) -> OneClickResult:
    """Box of the object under ``click_xyz`` ((3,) LiDAR frame), or ok=False with the reason.

    ``class_name``: the class the annotator chose before clicking, when the tool knows it (a KITTI
    name); the cluster is then split down to that class's size and fitted as one. None (the
    default): the class is guessed from the size, as before.
    """
    t0 = time.perf_counter()
    prm = params or OneClickParams()
    ctx = context
    known = _known_class(class_name)
    click = _parse_click(click_xyz)
    if click is None:
        return _fail("invalid click: expected three finite coordinates", t0)
    lo, hi = ctx.bounds
    if np.any(click[:2] < lo[:2] - FRAME_MARGIN) or np.any(click[:2] > hi[:2] + FRAME_MARGIN) \
            or click[2] < lo[2] - FRAME_MARGIN or click[2] > hi[2] + FRAME_MARGIN:
        return _fail("the click is outside the frame", t0)
    if ctx.tree is None:
        return _fail(f"{NO_OBJECT}: the frame has no foreground points", t0)
    diag: dict = {"mode": prm.mode, "segmenter": ctx.segmenter}
    if prm.mode == "dbscan":
        fg_pts = _dbscan(ctx, click, prm, diag)
    else:
        voxels = _grow(ctx, click, prm, diag, known)
        fg_pts = None if voxels is None else ctx.voxel_points(voxels)
    cut = diag.pop("_cut", None)  # voxels a split cut away from the cluster (kept out of the JSON)
    if fg_pts is None or fg_pts.size == 0:
        above = float(ctx.ground.height_above(click[None])[0])
        where = "the click is on the ground" if above < 0.3 else "no foreground points near the click"
        return _fail(f"{NO_OBJECT}: {where}", t0, **diag)
    if fg_pts.size < prm.min_points:
        return _fail(f"{NO_OBJECT}: only {fg_pts.size} points near the click "
                     f"(at least {prm.min_points} needed)", t0, **diag)
    sheet = None  # (n, c, tol) of a structure dropped from the cluster
    if prm.drop_structures and prm.mode == "grow":
        kept, sheet = drop_far_sheet(ctx, fg_pts, prm.sheet_rough_tol, prm.sheet_tall_above)
        diag["structure_points"] = int(fg_pts.size - kept.size)
        fg_pts = kept
    if prm.drop_poles and prm.mode == "grow" and known not in VEHICLE_CLASSES:
        xyz = ctx.fg_xyz[fg_pts]
        rest = pole_mask(xyz, ctx.ground.height_above(xyz))
        if rest is not None:
            diag["pole_points"] = int(fg_pts.size - np.count_nonzero(rest))
            fg_pts = fg_pts[rest]
    cls = _segmenter_class(ctx, fg_pts)
    diag["class_source"] = "segmenter" if cls else "size"
    if known is not None:
        cls, diag["class_source"] = known, "user"
    elif diag.get("people_split") and cls is None:
        cls, diag["class_source"] = "Pedestrian", "people split"  # the split saw heads
    xyz = ctx.fg_xyz[fg_pts]
    # a segmenter's "vehicle" leaves the size to tell Car, Van or Truck
    ground = local_ground(ctx.ground, xyz, prm) if prm.mode == "grow" else ctx.ground
    diag["ground_capped"] = ground is not ctx.ground
    fit = fit_cluster(xyz, ground, prm, class_name=cls, visibility=ctx.range_image)
    # pieces are what a sparse object falls into; the people a split parted are no such pieces
    if prm.merge_pieces and prm.mode == "grow" and fit.reach is not None and not diag.get("people_split"):
        merged = _merge_pieces(ctx, fg_pts, fit, prm, cut, sheet if prm.sheet_not_piece else None)
        if merged is not None and prm.drop_structures:
            merged, _ = drop_far_sheet(ctx, merged, prm.sheet_rough_tol, prm.sheet_tall_above)
            merged = None if merged.size <= fg_pts.size else merged
        if merged is not None:
            refit = fit_cluster(ctx.fg_xyz[merged], ground, prm, class_name=cls,
                                visibility=ctx.range_image)
            prior = SIZE_PRIORS.get(refit.class_name)
            if prior is None or not _too_big(refit.diagnostics["observed_extent"], prior):
                diag["merged_points"] = int(merged.size - fg_pts.size)
                fg_pts, fit = merged, refit
    diag.update(fit.diagnostics)
    diag["cluster_points"] = int(fg_pts.size)
    diag["ms"] = (time.perf_counter() - t0) * 1000.0
    box = fit.box
    if not np.all(np.isfinite(box)):
        return _fail(f"{NO_OBJECT}: the cluster gives no valid box", t0, **diag)
    indices = np.sort(ctx.fg_index[fg_pts])
    return OneClickResult(True, "", box, fit.class_name, indices, diag)
