// Mouse work in the views: pick points (one-click), select boxes, drag boxes in the 2D views
// (move inside, resize at an edge, rotate at the round handle in the bird's-eye view), draw a
// box in the bird's-eye view, and pan/zoom the orthographic views.

import { fromBox, toBox, wrapYaw } from "../common/geometry.js";
import { toast } from "./ui.js";

const CLICK_PX = 5;
const EDGE_PX = 8;
const MIN_SIDE = 0.1;

export class Interactions {
  constructor(app) {
    this.app = app;
    this.viewer = app.viewer;
    this.drag = null;
    for (const name of ["main", "bev", "side", "front"]) {
      const el = this.viewer.els[name];
      el.addEventListener("pointerdown", (e) => this.down(name, e));
      el.addEventListener("pointermove", (e) => this.move(name, e));
      el.addEventListener("pointerup", (e) => this.up(name, e));
      el.addEventListener("pointercancel", () => this.cancel());
      el.addEventListener("contextmenu", (e) => e.preventDefault());
      if (name !== "main") el.addEventListener("wheel", (e) => this.wheel(name, e), { passive: false });
    }
  }

  // --- hit tests -------------------------------------------------------------------------------

  // What a press at the pointer grabs in an orthographic view: {mode, uid, box} or null.
  grab(name, e) {
    const v = this.viewer;
    const tol = EDGE_PX * v.metresPerPixel(name);
    const sel = this.app.selected();
    if (name === "bev") {
      const w = v.unproject("bev", e.clientX, e.clientY);
      if (sel && !sel.locked) {
        const [hx, hy] = v.rotateHandle(sel.box);
        if (Math.hypot(w.x - hx, w.y - hy) <= Math.max(0.35, tol * 1.5)) return { mode: "rotate", uid: sel.uid, box: sel.box };
      }
      const order = sel ? [sel, ...this.app.frameBoxes().filter((b) => b.uid !== sel.uid)] : this.app.frameBoxes();
      for (const b of order) {
        const [lx, ly] = toBox(b.box, w.x, w.y, b.box[2]);
        const hl = b.box[3] / 2, hw = b.box[4] / 2;
        const t = b.uid === (sel && sel.uid) ? tol : 0;
        if (Math.abs(lx) > hl + t || Math.abs(ly) > hw + t) continue;
        if (b.locked || b.uid !== (sel && sel.uid)) return { mode: "move", uid: b.uid, box: b.box, select: true };
        let edges = "";
        if (Math.abs(lx - hl) < tol) edges += "x+"; else if (Math.abs(lx + hl) < tol) edges += "x-";
        if (Math.abs(ly - hw) < tol) edges += "y+"; else if (Math.abs(ly + hw) < tol) edges += "y-";
        return { mode: edges || "move", uid: b.uid, box: b.box };
      }
      return null;
    }
    if (!sel || (name !== "side" && name !== "front")) return null;
    const [u, z] = v.boxViewCoords(name, sel.box, e.clientX, e.clientY);
    const half = name === "side" ? sel.box[3] / 2 : sel.box[4] / 2, hh = sel.box[5] / 2;
    if (Math.abs(u) > half + tol || Math.abs(z) > hh + tol) return null;
    if (sel.locked) return { mode: "locked", uid: sel.uid, box: sel.box };
    const axis = name === "side" ? "x" : "y"; // u is box-local, whichever way the view faces
    let edges = "";
    if (Math.abs(u - half) < tol) edges += axis + "+"; else if (Math.abs(u + half) < tol) edges += axis + "-";
    if (Math.abs(z - hh) < tol) edges += "z+"; else if (Math.abs(z + hh) < tol) edges += "z-";
    return { mode: edges || "move", uid: sel.uid, box: sel.box };
  }

  cursorFor(mode) {
    if (!mode) return "";
    if (mode === "rotate") return "grab";
    if (mode === "move") return "move";
    if (mode === "locked") return "not-allowed";
    if (mode.length > 2) return "nwse-resize";
    return "crosshair";
  }

  // --- pointer events --------------------------------------------------------------------------

  down(name, e) {
    if (e.button !== 0 && e.button !== 2) return;
    const app = this.app;
    const start = { name, x: e.clientX, y: e.clientY, t: performance.now(), button: e.button };
    app.session.activity();
    if (name === "main") { this.drag = { kind: "orbit", ...start }; return; }
    e.currentTarget.setPointerCapture(e.pointerId);
    if (e.button === 2) { this.drag = { kind: "pan", ...start, last: start }; return; }
    if (name === "bev" && app.mode === "draw" && app.writable()) {
      const w = this.viewer.unproject("bev", e.clientX, e.clientY);
      this.drag = { kind: "draw", ...start, from: [w.x, w.y] };
      return;
    }
    const g = app.mode === "select" || app.mode === "draw" ? this.grab(name, e) : null;
    if (g && g.mode === "locked") { toast("This box is locked: press L to unlock it first."); this.drag = { kind: "pan", ...start, last: start }; return; }
    if (g) {
      if (g.select) app.select(g.uid);
      const box = app.store.get(g.uid).box.slice();
      const locked = app.store.get(g.uid).locked;
      this.drag = { kind: locked ? "pan" : "edit", ...start, last: start, grab: g, box0: box, now: box, name };
      if (!locked) this.viewer.freezeBoxViews = true;
      return;
    }
    this.drag = { kind: "pan", ...start, last: start };
  }

  move(name, e) {
    const d = this.drag;
    if (!d || d.name !== name) {
      if (!d && name !== "main" && this.app.mode !== "oneclick") {
        const g = this.grab(name, e);
        e.currentTarget.style.cursor = this.app.mode === "draw" && name === "bev" && !g ? "crosshair" : this.cursorFor(g && g.mode);
      }
      return;
    }
    const v = this.viewer;
    if (d.kind === "pan") {
      if (name === "bev") {
        const a = v.unproject("bev", d.last.x, d.last.y), b = v.unproject("bev", e.clientX, e.clientY);
        v.cameras.bev.position.x += a.x - b.x;
        v.cameras.bev.position.y += a.y - b.y;
        v.cameras.bev.updateMatrixWorld();
        v.requestRender();
      }
      d.last = { x: e.clientX, y: e.clientY };
      return;
    }
    if (d.kind === "draw") {
      const w = v.unproject("bev", e.clientX, e.clientY);
      d.to = [w.x, w.y];
      v.setPreview(this.drawnBox(d));
      return;
    }
    if (d.kind === "edit") {
      d.now = this.edited(d, e);
      d.moved = true;
      this.app.previewBox(d.grab.uid, d.now);
    }
  }

  up(name, e) {
    const d = this.drag;
    this.drag = null;
    if (!d) return;
    this.viewer.freezeBoxViews = false;
    const app = this.app;
    const isClick = Math.hypot(e.clientX - d.x, e.clientY - d.y) < CLICK_PX && performance.now() - d.t < 600 && d.button === 0;
    if (d.kind === "draw") {
      this.viewer.setPreview(null);
      if (d.to) {
        const box = this.drawnBox(d);
        if (box[3] >= 0.3 && box[4] >= 0.2) app.tools.createDrawn(box);
      }
      return;
    }
    if (d.kind === "edit") {
      if (d.moved && !isClick) {
        if (app.commitGeometry(d.grab.uid, d.now, `drag ${d.grab.mode}`)) app.action("drag", d.grab.uid, { mode: d.grab.mode, view: d.name });
      } else app.previewBox(d.grab.uid, null);
      this.viewer.fitBoxViews();
      this.viewer.requestRender();
      return;
    }
    if (!isClick) return;
    this.click(name, e);
  }

  cancel() {
    if (this.drag && this.drag.kind === "edit") this.app.previewBox(this.drag.grab.uid, null);
    if (this.drag && this.drag.kind === "draw") this.viewer.setPreview(null);
    this.drag = null;
    this.viewer.freezeBoxViews = false;
  }

  click(name, e) {
    const app = this.app, v = this.viewer;
    if (app.mode === "oneclick" || app.keys.cHeld) {
      let p = null;
      if (name === "main") p = v.pickPoint3D(e.clientX, e.clientY);
      else if (name === "bev") p = app.tools.pointNearBev(e.clientX, e.clientY);
      else { toast("One-click works in the 3D and bird's-eye views."); return; }
      if (!p) { toast("No point under the pointer: click on the object's points."); return; }
      if (app.keys.cHeld) app.keys.cHeldUsed = true;
      app.tools.oneClickAt(p);
      return;
    }
    if (name === "main") {
      const uid = v.pickBox3D(e.clientX, e.clientY);
      app.select(uid || null);
      return;
    }
    if (name === "bev") {
      const g = this.grab("bev", e);
      if (g) { app.select(g.uid); return; }
      const w = v.unproject("bev", e.clientX, e.clientY);
      if (!app.trackProposals.highlightAt(w.x, w.y) && !app.proposals.highlightAt(w.x, w.y)) app.select(null);
    }
  }

  wheel(name, e) {
    e.preventDefault();
    const v = this.viewer;
    const f = Math.exp(-e.deltaY * 0.0015);
    if (name === "bev") {
      const cam = v.cameras.bev;
      const before = v.unproject("bev", e.clientX, e.clientY);
      cam.zoom = Math.min(200, Math.max(0.2, cam.zoom * f));
      cam.updateProjectionMatrix();
      const after = v.unproject("bev", e.clientX, e.clientY);
      cam.position.x += before.x - after.x;
      cam.position.y += before.y - after.y;
      cam.updateMatrixWorld();
    } else {
      v.boxZoom[name] = Math.min(20, Math.max(0.2, v.boxZoom[name] * f));
      v.fitBoxViews();
    }
    v.requestRender();
  }

  // --- geometry of a drag --------------------------------------------------------------------------

  drawnBox(d) {
    const [x0, y0] = d.from, [x1, y1] = d.to || d.from;
    const dx = Math.abs(x1 - x0), dy = Math.abs(y1 - y0);
    const z = this.app.tools.groundGuess();
    const long = Math.max(dx, dy), short = Math.min(dx, dy);
    return [(x0 + x1) / 2, (y0 + y1) / 2, z + 0.8, long, short, 1.6, dx >= dy ? 0 : Math.PI / 2];
  }

  edited(d, e) {
    const v = this.viewer, b0 = d.box0, mode = d.grab.mode;
    const out = b0.slice();
    if (d.name === "bev") {
      const a = v.unproject("bev", d.x, d.y), w = v.unproject("bev", e.clientX, e.clientY);
      if (mode === "move") { out[0] = b0[0] + (w.x - a.x); out[1] = b0[1] + (w.y - a.y); return out; }
      if (mode === "rotate") {
        const a0 = Math.atan2(a.y - b0[1], a.x - b0[0]), a1 = Math.atan2(w.y - b0[1], w.x - b0[0]);
        out[6] = wrapYaw(b0[6] + (a1 - a0));
        return out;
      }
      const [ax, ay] = toBox(b0, a.x, a.y, b0[2]), [wx, wy] = toBox(b0, w.x, w.y, b0[2]);
      return resize(b0, mode, { x: wx - ax, y: wy - ay, z: 0 });
    }
    const [u0, z0] = v.boxViewCoords(d.name, b0, d.x, d.y);
    const [u1, z1] = v.boxViewCoords(d.name, b0, e.clientX, e.clientY);
    const du = u1 - u0, dz = z1 - z0;
    const delta = d.name === "side" ? { x: du, y: 0, z: dz } : { x: 0, y: du, z: dz };
    if (mode === "move") {
      const [x, y, z] = fromBox(b0, delta.x, delta.y, delta.z);
      out[0] = x; out[1] = y; out[2] = z;
      return out;
    }
    return resize(b0, mode, delta);
  }
}

// Move the grabbed edges by delta (box frame); the opposite edges stay where they are.
export function resize(b0, mode, delta) {
  let [sx, sy, sz] = [0, 0, 0];
  let [l, w, h] = [b0[3], b0[4], b0[5]];
  const edge = (axis, sign, size, d) => {
    const next = Math.max(MIN_SIDE, size + sign * d);
    return [next, (sign * (next - size)) / 2];
  };
  for (const m of mode.match(/[xyz][+-]/g) || []) {
    const sign = m[1] === "+" ? 1 : -1;
    if (m[0] === "x") [l, sx] = edge("x", sign, l, delta.x);
    if (m[0] === "y") [w, sy] = edge("y", sign, w, delta.y);
    if (m[0] === "z") [h, sz] = edge("z", sign, h, delta.z);
  }
  const [x, y, z] = fromBox(b0, sx, sy, sz);
  return [x, y, z, l, w, h, b0[6]];
}
