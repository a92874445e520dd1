// Box maths in the engine's convention (sane/boxes.py): [x, y, z, l, w, h, yaw], geometric centre,
// yaw about +z from +x. Shared by the annotation tool (static/annotate/) and the review page (static/review/).

export const TAU = Math.PI * 2;

export function wrapYaw(a) {
  let r = (a + Math.PI) % TAU;
  if (r < 0) r += TAU;
  return r - Math.PI;
}

// A point in the box's own frame (x along the heading, y to its left, z up).
export function toBox(box, x, y, z) {
  const c = Math.cos(box[6]), s = Math.sin(box[6]);
  const dx = x - box[0], dy = y - box[1];
  return [c * dx + s * dy, -s * dx + c * dy, z - box[2]];
}

export function fromBox(box, lx, ly, lz) {
  const c = Math.cos(box[6]), s = Math.sin(box[6]);
  return [box[0] + c * lx - s * ly, box[1] + s * lx + c * ly, box[2] + lz];
}

export function contains(box, x, y, z, margin = 0) {
  const [lx, ly, lz] = toBox(box, x, y, z);
  return Math.abs(lx) <= box[3] / 2 + margin && Math.abs(ly) <= box[4] / 2 + margin && Math.abs(lz) <= box[5] / 2 + margin;
}

// Where the heading handle of a box stands: 0.8 m ahead of its front face, at its centre height.
export const HANDLE_REACH = 0.8;
export function handlePoint(box) {
  const [x, y] = fromBox(box, box[3] / 2 + HANDLE_REACH, 0, 0);
  return [x, y];
}

export function footprintContains(box, x, y, margin = 0) {
  const [lx, ly] = toBox(box, x, y, box[2]);
  return Math.abs(lx) <= box[3] / 2 + margin && Math.abs(ly) <= box[4] / 2 + margin;
}

// Bird's-eye bounding rectangle [xmin, xmax, ymin, ymax] of a box.
export function bevBounds(box, margin = 0) {
  const c = Math.abs(Math.cos(box[6])), s = Math.abs(Math.sin(box[6]));
  const hx = (box[3] * c + box[4] * s) / 2 + margin, hy = (box[3] * s + box[4] * c) / 2 + margin;
  return [box[0] - hx, box[0] + hx, box[1] - hy, box[1] + hy];
}

// Bird's-eye corners [[x, y] * 4], counter-clockwise from front-right (sane.boxes.bev_corners).
export function footprintCorners(box) {
  const c = Math.cos(box[6]), s = Math.sin(box[6]), l = box[3] / 2, w = box[4] / 2;
  return [[l, -w], [l, w], [-l, w], [-l, -w]].map(([u, v]) => [box[0] + c * u - s * v, box[1] + s * u + c * v]);
}

// Separating-axis test of two footprints (true when they overlap by more than a sliver).
export function footprintsOverlap(a, b) {
  const pa = footprintCorners(a), pb = footprintCorners(b);
  for (const yaw of [a[6], a[6] + Math.PI / 2, b[6], b[6] + Math.PI / 2]) {
    const ax = [Math.cos(yaw), Math.sin(yaw)];
    const proj = (pts) => pts.map(([x, y]) => x * ax[0] + y * ax[1]);
    const ra = proj(pa), rb = proj(pb);
    if (Math.max(...ra) <= Math.min(...rb) + 0.05 || Math.max(...rb) <= Math.min(...ra) + 0.05) return false;
  }
  return true;
}

// A grid over x, y so "points in this box" touches only the cells under it.
export class PointIndex {
  constructor(positions, cell = 1.0) {
    const n = positions.length / 3;
    this.positions = positions;
    this.cell = cell;
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    for (let i = 0; i < n; i++) {
      const x = positions[3 * i], y = positions[3 * i + 1];
      if (x < xmin) xmin = x; if (x > xmax) xmax = x;
      if (y < ymin) ymin = y; if (y > ymax) ymax = y;
    }
    if (!n) { xmin = xmax = ymin = ymax = 0; }
    this.xmin = xmin; this.ymin = ymin;
    this.nx = Math.max(1, Math.floor((xmax - xmin) / cell) + 1);
    this.ny = Math.max(1, Math.floor((ymax - ymin) / cell) + 1);
    const cellOf = new Int32Array(n);
    const counts = new Int32Array(this.nx * this.ny + 1);
    for (let i = 0; i < n; i++) {
      const cx = Math.floor((positions[3 * i] - xmin) / cell), cy = Math.floor((positions[3 * i + 1] - ymin) / cell);
      const k = cx * this.ny + cy;
      cellOf[i] = k;
      counts[k + 1]++;
    }
    for (let k = 1; k < counts.length; k++) counts[k] += counts[k - 1];
    this.start = counts.slice();
    const fill = counts.slice(0, -1);
    this.order = new Int32Array(n);
    for (let i = 0; i < n; i++) this.order[fill[cellOf[i]]++] = i;
  }

  // Calls fn(i) for every point whose cell meets the rectangle.
  query(xmin, xmax, ymin, ymax, fn) {
    const c = this.cell;
    const x0 = Math.max(0, Math.floor((xmin - this.xmin) / c)), x1 = Math.min(this.nx - 1, Math.floor((xmax - this.xmin) / c));
    const y0 = Math.max(0, Math.floor((ymin - this.ymin) / c)), y1 = Math.min(this.ny - 1, Math.floor((ymax - this.ymin) / c));
    for (let cx = x0; cx <= x1; cx++) {
      for (let cy = y0; cy <= y1; cy++) {
        const k = cx * this.ny + cy;
        for (let j = this.start[k]; j < this.start[k + 1]; j++) fn(this.order[j]);
      }
    }
  }

  inBox(box, margin = 0) {
    const out = [];
    const p = this.positions;
    const [a, b, c, d] = bevBounds(box, margin);
    this.query(a, b, c, d, (i) => { if (contains(box, p[3 * i], p[3 * i + 1], p[3 * i + 2], margin)) out.push(i); });
    return out;
  }

  // The highest point within r (m, bird's-eye) of (x, y): what a click in the top view means.
  highestNear(x, y, r) {
    let best = -1, bestZ = -Infinity;
    const p = this.positions, r2 = r * r;
    this.query(x - r, x + r, y - r, y + r, (i) => {
      const dx = p[3 * i] - x, dy = p[3 * i + 1] - y;
      if (dx * dx + dy * dy <= r2 && p[3 * i + 2] > bestZ) { bestZ = p[3 * i + 2]; best = i; }
    });
    return best;
  }

  // Heights under a footprint: [ground (low percentile), top] for a box drawn by hand.
  heightRange(box) {
    const zs = [];
    const p = this.positions;
    const [a, b, c, d] = bevBounds(box);
    this.query(a, b, c, d, (i) => { if (footprintContains(box, p[3 * i], p[3 * i + 1])) zs.push(p[3 * i + 2]); });
    if (zs.length < 3) return null;
    zs.sort((u, v) => u - v);
    return [zs[Math.floor(0.02 * (zs.length - 1))], zs[zs.length - 1]];
  }
}
