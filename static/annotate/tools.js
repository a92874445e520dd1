// The engine's tools in the page: one-click (a point -> the object's box), a box drawn by hand
// (its height from the points under it), re-fit and height estimation of the selected box (the
// engine's fit: part of one-click, so only where the configuration has the oneclick feature).

import { NetworkError } from "../common/api.js";
import { contains } from "../common/geometry.js";
import { busy, toast } from "./ui.js";

export class BoxTools {
  constructor(app) { this.app = app; }

  groundGuess() { return this.app.current ? this.app.current.ground : -1.7; }

  createDrawn(box) {
    const app = this.app;
    if (!app.writable()) return;
    const range = app.current.index.heightRange(box);
    if (range && range[1] - range[0] > 0.3) { box[2] = (range[0] + range[1]) / 2; box[5] = Math.min(5, range[1] - range[0]); }
    const uid = app.create({ frame: app.frame, track_id: app.store.nextTrackId(), class_name: app.lastClass, source: "manual",
                             locked: false, deleted: false, box }, "draw a box");
    if (uid) app.action("draw", uid);
  }

  // The highest point near the pointer in the bird's-eye view: what a click there means.
  pointNearBev(clientX, clientY) {
    const { viewer, current } = this.app;
    const w = viewer.unproject("bev", clientX, clientY);
    const r = Math.max(0.3, 6 * viewer.metresPerPixel("bev"));
    const i = current.index.highestNear(w.x, w.y, r);
    if (i < 0) return null;
    const p = current.decoded.positions;
    return [p[3 * i], p[3 * i + 1], p[3 * i + 2]];
  }

  async oneClickAt(p) {
    const app = this.app, metrics = app.metrics;
    if (!app.writable()) return;
    if (!app.features.has("oneclick")) { toast("One-click is not part of this task: draw boxes with B."); return; }
    const hit = app.frameBoxes().find((b) => contains(b.box, p[0], p[1], p[2], 0.05));
    if (hit) { app.select(hit.uid); toast(`Already boxed: ${hit.class_name} #${hit.track_id}.`); return; }
    const frame = app.frame, t0 = performance.now();
    const join = this.trackToJoin(p);
    busy("One-click…");
    let res;
    try {
      res = await app.api.post(`frames/${frame}/oneclick/`, join ? { click: p, track_id: join.track_id } : { click: p });
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "One-click needs the server (offline). Draw the box with B instead." : err.message, "error");
      return;
    }
    busy(null);
    metrics.oneclick_fetch_ms.push(performance.now() - t0);
    const timing = performance.getEntriesByType("resource").filter((e) => e.name.endsWith(`/frames/${frame}/oneclick/`)).pop();
    if (timing && timing.responseStart) metrics.oneclick_wait_ms.push(timing.responseStart - timing.requestStart);
    performance.clearResourceTimings();
    if (!res.ok) { app.action("click", null, { found: false }); toast(`One-click: ${res.reason}.`); return; }
    this.addOneClickBox(res, frame, join);
    await app.viewer.nextRender();
    metrics.oneclick_ms.push(performance.now() - t0);
    metrics.oneclick_server_ms.push(res.ms);
  }

  // The box of a one-click answer (the point cloud's or the image's): one undo step, one "click" action.
  addOneClickBox(res, frame, join, data = {}) {
    const app = this.app;
    const cls = join ? join.class_name : res.class_name && app.ontology.includes(res.class_name) ? res.class_name : app.lastClass;
    const free = join && !app.store.byTrack(frame, join.track_id); // still free (nothing made meanwhile)
    const uid = app.create({ frame, track_id: free ? join.track_id : app.store.nextTrackId(), class_name: cls, source: "one_click",
                             locked: false, deleted: false, interpolated: false, box: res.box }, "one-click");
    if (uid) app.action("click", uid, data);
    if (uid && free) {
      app.joinTrack = null;
      toast(`Joined track #${join.track_id}${res.track_size ? ` with its size ${res.track_size.map((v) => v.toFixed(2)).join(" × ")} m` : ""}${res.track_front === "turned" ? ", turned to face the way the track faces" : ""}.`);
    }
    return uid;
  }

  // A click in the camera image (pixel [u, v] of the original image): the server casts the pixel's ray
  // into the points and one-clicks the first object along it; the same box, messages and undo as above.
  async imageClickAt(camera, pixel) {
    const app = this.app;
    if (!app.writable()) return;
    if (!app.features.has("oneclick")) { toast("One-click is not part of this task: draw boxes with B."); return; }
    const frame = app.frame;
    const join = app.joinTrack && !app.store.byTrack(frame, app.joinTrack.track_id) ? app.joinTrack : null;
    const body = { camera, pixel: pixel.map((v) => Math.round(v * 10) / 10) };
    busy("One-click…");
    let res;
    try {
      res = await app.api.post(`frames/${frame}/image-click/`, join ? { ...body, track_id: join.track_id } : body);
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "One-click needs the server (offline). Draw the box with B instead." : err.message, "error");
      return;
    }
    busy(null);
    if (!res.ok) { app.action("click", null, { found: false, camera }); toast(`One-click: ${res.reason}.`); return; }
    const p = res.click;
    const hit = p && app.store.live(frame).find((b) => contains(b.box, p[0], p[1], p[2], 0.05));
    if (hit) { app.select(hit.uid); toast(`Already boxed: ${hit.class_name} #${hit.track_id}.`); return; }
    this.addOneClickBox(res, frame, join || (p ? this.trackToJoin(p) : null), { camera });
  }

  // The track a one-click at point p joins: the one the worker selected on another frame (app.joinTrack),
  // else a track with a box around p on the frame before or after and none on this frame; or null.
  trackToJoin(p) {
    const app = this.app;
    if (app.joinTrack && !app.store.byTrack(app.frame, app.joinTrack.track_id)) return app.joinTrack;
    for (const f of [app.frame - 1, app.frame + 1]) {
      const near = app.store.live(f).find((b) => !app.store.byTrack(app.frame, b.track_id) && contains(b.box, p[0], p[1], b.box[2], 1.0));
      if (near) return { track_id: near.track_id, class_name: near.class_name };
    }
    return null;
  }

  // G (kind "refit") and H (kind "height") on the selected box. The re-fit comes back as the better
  // fit of the object's points of the re-fit and the box as it was (the server's "kept"), and the
  // toast says which one and why.
  async serverFit(kind) {
    const app = this.app;
    const b = app.selected();
    if (!b || !app.writable()) { if (!b) toast("Select a box first."); return; }
    if (b.locked) { toast("This box is locked: press L to unlock it first."); return; }
    busy(kind === "refit" ? "Re-fitting…" : "Estimating the height…");
    try {
      const res = await app.api.post(`frames/${b.frame}/${kind === "refit" ? "refit" : "estimate-height"}/`, { box: b.box, class_name: b.class_name });
      if (app.edit(b.uid, { box: res.box }, kind === "refit" ? "re-fit" : "estimate height")) app.action("key", b.uid, { op: kind });
      if (kind === "refit" && res.kept === "original") toast(`Re-fit: your box is kept, ${res.reason}.`);
      else if (kind === "refit") toast(`Re-fitted: ${res.reason}.`);
    } catch (err) {
      toast(err instanceof NetworkError ? "This needs the server (offline)." : err.message, "error");
    } finally { busy(null); }
  }
}
