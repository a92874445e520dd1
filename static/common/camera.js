// A camera image beside the points, for both tools: the projection maths of sane/camera.py (a LiDAR
// point x lands at pixel h[:2] / h[2], h = projection (3x4) @ cam_from_lidar (4x4) @ [x, 1]; a box's
// edges are clipped to depth >= NEAR before dividing), the image fetched at the width the panel needs
// (a small cache per frame and camera), and CameraPanel: a <canvas> that draws the image, the boxes as
// projected cuboids and, on request, the LiDAR points coloured by depth.
// A camera is the API's {camera, width, height, projection: [12], cam_from_lidar: [16], url}.

import { footprintCorners } from "./geometry.js";

export const NEAR = 0.1; // metres: the near plane for clipping

// The 12 cuboid edges over the corners' order (4 bottom corners as footprintCorners, then the 4 top
// ones), then the cross on the front face (the heading, as the 3D views draw it).
const EDGES = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]];
const FRONT_CROSS = [[0, 5], [1, 4]];

// projection @ cam_from_lidar: the 3x4 (12 numbers, row-major) from a LiDAR point to a homogeneous pixel.
export function fullMatrix(cam) {
  const P = cam.projection, T = cam.cam_from_lidar, out = new Float64Array(12);
  for (let r = 0; r < 3; r++) {
    for (let c = 0; c < 4; c++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += P[4 * r + k] * T[4 * k + c];
      out[4 * r + c] = s;
    }
  }
  return out;
}

// [u * w, v * w, w] of a point (w: the depth).
export function homogeneous(M, x, y, z) {
  return [M[0] * x + M[1] * y + M[2] * z + M[3], M[4] * x + M[5] * y + M[6] * z + M[7], M[8] * x + M[9] * y + M[10] * z + M[11]];
}

// [u, v, depth] of a point; u, v are not finite where the depth is 0.
export function projectPoint(M, x, y, z) {
  const [a, b, w] = homogeneous(M, x, y, z);
  return [a / w, b / w, w];
}

export function boxCorners(box) {
  const foot = footprintCorners(box), lo = box[2] - box[5] / 2, hi = box[2] + box[5] / 2;
  return [...foot.map(([x, y]) => [x, y, lo]), ...foot.map(([x, y]) => [x, y, hi])];
}

// The segment between two homogeneous points clipped to depth >= NEAR: [u0, v0, u1, v1], or null.
function clipSegment(a, c) {
  if (a[2] < NEAR && c[2] < NEAR) return null;
  const cut = (p, q) => { const t = (NEAR - p[2]) / (q[2] - p[2]); return [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), NEAR]; };
  const p = a[2] < NEAR ? cut(a, c) : a, q = c[2] < NEAR ? cut(c, a) : c;
  return [p[0] / p[2], p[1] / p[2], q[0] / q[2], q[1] / q[2]];
}

// A box's edges in pixels, clipped to the near plane (none when it is behind): [[u0, v0, u1, v1], ...].
// front: also the cross on its front face (after the 12 edges).
export function boxEdges(M, box, front = false) {
  const h = boxCorners(box).map(([x, y, z]) => homogeneous(M, x, y, z));
  const out = [];
  for (const [i, j] of front ? [...EDGES, ...FRONT_CROSS] : EDGES) {
    const s = clipSegment(h[i], h[j]);
    if (s) out.push(s);
  }
  return out;
}

// The bounds [x1, y1, x2, y2] of the clipped 12 edges, unclamped; null when the box is behind.
export function rawRectangle(M, box) {
  const edges = boxEdges(M, box);
  if (!edges.length) return null;
  let x1 = Infinity, y1 = Infinity, x2 = -Infinity, y2 = -Infinity;
  for (const [a, b, c, d] of edges) {
    x1 = Math.min(x1, a, c); x2 = Math.max(x2, a, c); y1 = Math.min(y1, b, d); y2 = Math.max(y2, b, d);
  }
  return [x1, y1, x2, y2];
}

// The share of the box's projected rectangle inside the image (0: not seen), as Camera.sees.
export function sees(cam, box, M = fullMatrix(cam)) {
  const r = rawRectangle(M, box);
  if (!r) return 0;
  const area = (r[2] - r[0]) * (r[3] - r[1]);
  if (!(area > 0) || r[0] > cam.width || r[2] < 0 || r[1] > cam.height || r[3] < 0) return 0;
  const cw = Math.min(r[2], cam.width) - Math.max(r[0], 0), ch = Math.min(r[3], cam.height) - Math.max(r[1], 0);
  return Math.min(1, Math.max(0, (cw * ch) / area));
}

// The camera that sees the box best; the first one when none sees it (or no box).
export function bestCamera(cameras, box) {
  if (!cameras.length) return null;
  if (!box) return cameras[0];
  let best = cameras[0], share = 0;
  for (const cam of cameras) {
    const s = sees(cam, box);
    if (s > share + 1e-9) { best = cam; share = s; }
  }
  return best;
}

// --- the image ---------------------------------------------------------------------------------

// The image at a width (a JPEG no wider than it; the original at null), through the API client's media()
// (its headers; the original may come from the bucket by a signed URL).
export async function fetchImage(api, url, width) {
  const sep = url.includes("?") ? "&" : "?";
  let res;
  try {
    res = await api.media(url + (width ? `${sep}width=${width}` : ""));
  } catch (err) {
    throw new Error(`the image could not be loaded (${err.status ? `HTTP ${err.status}` : err.message})`);
  }
  return createImageBitmap(await res.blob());
}

// The last few images, one per key (frame and camera), each at the widest width asked so far.
export class ImageCache {
  constructor(api, size = 6) {
    this.api = api;
    this.size = size;
    this.map = new Map(); // key -> {width, promise}; oldest first
    this.requests = 0;
  }

  get(key, url, width) {
    const hit = this.map.get(key);
    this.map.delete(key);
    if (hit && hit.width >= width) { this.map.set(key, hit); return hit.promise; }
    this.requests++;
    const entry = { width, promise: fetchImage(this.api, url, width) };
    this.map.set(key, entry);
    entry.promise.catch(() => { if (this.map.get(key) === entry) this.map.delete(key); });
    while (this.map.size > this.size) this.map.delete(this.map.keys().next().value);
    return entry.promise;
  }
}

// --- the panel ---------------------------------------------------------------------------------

// Depth colours of the point overlay: near red through yellow and green to far blue.
const DEPTH_STEPS = 48, DEPTH_FAR = 60;
const DEPTH_COLORS = Array.from({ length: DEPTH_STEPS }, (_, k) => `hsl(${Math.round((240 * k) / (DEPTH_STEPS - 1))}, 95%, 55%)`);

export class CameraPanel {
  // onClick([u, v], event): a click on the image, in the original image's pixels.
  constructor(canvas, { onClick = null } = {}) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.camera = null;
    this.M = null;
    this.image = null;
    this.message = "";
    this.boxes = [];
    this.positions = null;
    this.projected = null; // the points in the image: {uv: Float32Array, bucket: Uint8Array, count}
    this.pointsOn = false;
    this.drawnBoxes = 0;
    this.drawnPoints = 0;
    this.drawnKinds = {}; // drawn boxes per item.kind (items that name one), for the tests
    this.hits = []; // [{rect, depth, item}] of the drawn boxes, for boxAt
    this.fit = { s: 1, ox: 0, oy: 0 };
    canvas.addEventListener("click", (e) => {
      const px = this.toImage(e.clientX, e.clientY);
      if (px && onClick) onClick(px, e);
    });
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  // cam: a camera of the API (or null); the points and the image go when it changes.
  setCamera(cam) {
    if (cam === this.camera) return;
    this.camera = cam;
    this.M = cam ? fullMatrix(cam) : null;
    this.image = null;
    this.projected = null;
  }

  setImage(bitmap, message = "") { this.image = bitmap; this.message = message; }

  // [{box, color (CSS), selected, dashed, kind, ...}]: anything else is kept for boxAt; kind (optional) is
  // counted in debug().drawnKinds.
  setBoxes(list) { this.boxes = list || []; }

  // The frame's points (Float32Array x, y, z per point), for the overlay.
  setPoints(positions) {
    if (positions === this.positions) return;
    this.positions = positions;
    this.projected = null;
  }

  showPoints(on) { this.pointsOn = on; }

  // The width (device pixels) the image needs to fill the panel: the fetch width, in steps of 128.
  neededWidth() {
    if (!this.camera) return 0;
    const r = this.canvas.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
    const s = Math.min(r.width / this.camera.width, r.height / this.camera.height);
    const w = Math.ceil((this.camera.width * s * dpr) / 128) * 128;
    return Math.max(64, Math.min(4096, this.camera.width, w));
  }

  // A client position -> [u, v] in the original image, or null outside it.
  toImage(clientX, clientY) {
    if (!this.camera) return null;
    const r = this.canvas.getBoundingClientRect(), { s, ox, oy } = this.fit;
    const u = (clientX - r.left - ox) / s, v = (clientY - r.top - oy) / s;
    return u >= 0 && v >= 0 && u < this.camera.width && v < this.camera.height ? [u, v] : null;
  }

  // [u, v] of the original image -> the client position (tests click there).
  toClient(u, v) {
    const r = this.canvas.getBoundingClientRect(), { s, ox, oy } = this.fit;
    return { x: r.left + ox + u * s, y: r.top + oy + v * s };
  }

  // The nearest drawn box whose projected rectangle holds the pixel [u, v], or null.
  boxAt(u, v) {
    let best = null;
    for (const h of this.hits) {
      const [x1, y1, x2, y2] = h.rect;
      if (u >= x1 && u <= x2 && v >= y1 && v <= y2 && (!best || h.depth < best.depth)) best = h;
    }
    return best ? best.item : null;
  }

  project() {
    const p = this.positions, M = this.M, cam = this.camera, n = p.length / 3;
    const uv = new Float32Array(2 * n), bucket = new Uint8Array(n);
    let k = 0;
    for (let i = 0; i < n; i++) {
      const [u, v, d] = projectPoint(M, p[3 * i], p[3 * i + 1], p[3 * i + 2]);
      if (!(d > NEAR) || u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
      uv[2 * k] = u; uv[2 * k + 1] = v;
      bucket[k++] = Math.min(DEPTH_STEPS - 1, Math.floor((d / DEPTH_FAR) * DEPTH_STEPS));
    }
    this.projected = { uv, bucket, count: k };
  }

  draw() {
    const c = this.canvas, ctx = this.ctx, dpr = window.devicePixelRatio || 1;
    const r = c.getBoundingClientRect();
    const w = Math.max(1, Math.round(r.width * dpr)), h = Math.max(1, Math.round(r.height * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#0b0f14";
    ctx.fillRect(0, 0, r.width, r.height);
    this.drawnBoxes = 0;
    this.drawnPoints = 0;
    this.drawnKinds = {};
    this.hits = [];
    const cam = this.camera;
    if (!cam || r.width < 2 || r.height < 2) return;
    const s = Math.min(r.width / cam.width, r.height / cam.height);
    const ox = (r.width - cam.width * s) / 2, oy = (r.height - cam.height * s) / 2;
    this.fit = { s, ox, oy };
    ctx.save();
    ctx.beginPath();
    ctx.rect(ox, oy, cam.width * s, cam.height * s);
    ctx.clip();
    if (this.image) ctx.drawImage(this.image, ox, oy, cam.width * s, cam.height * s);
    else {
      ctx.fillStyle = "#161b22";
      ctx.fillRect(ox, oy, cam.width * s, cam.height * s);
      ctx.fillStyle = "#8b949e";
      ctx.font = "13px system-ui, sans-serif";
      ctx.fillText(this.message || "Loading the image…", ox + 10, oy + 20);
    }
    if (this.pointsOn && this.positions) this.drawPoints(ctx, s, ox, oy);
    this.drawBoxes(ctx, s, ox, oy);
    ctx.restore();
  }

  drawPoints(ctx, s, ox, oy) {
    if (!this.projected) this.project();
    const { uv, bucket, count } = this.projected;
    const size = Math.max(1.5, 2 * s);
    for (let b = 0; b < DEPTH_STEPS; b++) {
      ctx.fillStyle = DEPTH_COLORS[b];
      ctx.beginPath();
      for (let i = 0; i < count; i++) if (bucket[i] === b) ctx.rect(ox + uv[2 * i] * s - size / 2, oy + uv[2 * i + 1] * s - size / 2, size, size);
      ctx.fill();
    }
    this.drawnPoints = count;
  }

  drawBoxes(ctx, s, ox, oy) {
    const cam = this.camera;
    // the selected box last, over the others
    const order = [...this.boxes].sort((a, b) => Number(!!a.selected) - Number(!!b.selected));
    for (const item of order) {
      if (sees(cam, item.box, this.M) <= 0) continue;
      const edges = boxEdges(this.M, item.box, true);
      const path = new Path2D();
      for (const [u0, v0, u1, v1] of edges) { path.moveTo(ox + u0 * s, oy + v0 * s); path.lineTo(ox + u1 * s, oy + v1 * s); }
      ctx.setLineDash(item.dashed ? [6, 4] : []);
      if (item.selected) {
        ctx.strokeStyle = "#000000aa"; ctx.lineWidth = 5; ctx.stroke(path);
        ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2.5; ctx.stroke(path);
      } else {
        ctx.strokeStyle = item.color || "#ffffff"; ctx.lineWidth = item.width || 1.5; ctx.stroke(path);
      }
      ctx.setLineDash([]);
      this.drawnBoxes++;
      if (item.kind) this.drawnKinds[item.kind] = (this.drawnKinds[item.kind] || 0) + 1;
      const depth = projectPoint(this.M, item.box[0], item.box[1], item.box[2])[2];
      this.hits.push({ rect: rawRectangle(this.M, item.box), depth, item });
    }
  }

  // What the tests read.
  debug() {
    return { camera: this.camera ? this.camera.camera : null, drawnBoxes: this.drawnBoxes, drawnKinds: { ...this.drawnKinds },
             drawnPoints: this.drawnPoints,
             pointsOn: this.pointsOn, imageWidth: this.image ? this.image.width : 0, fit: this.fit };
  }
}
