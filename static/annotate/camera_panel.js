// The camera image under the views (frames with an image only): the frame's boxes projected in their
// class colours (the selected one white and thicker, interpolated ones dashed), redrawn on every change
// (app.refresh), the LiDAR points over it on Y, hidden and shown again with Shift+I, its height dragged
// at its top edge. With several cameras it shows the one that sees the selected box best (the
// selector picks another). The image loads only once the first frame's points are on screen.
// A click in the image: on a box, selects it; elsewhere (one-click tasks) boxes the object there,
// through the same path as a one-click in the point cloud (tools.imageClickAt).

import { bestCamera, CameraPanel, ImageCache } from "../common/camera.js";
import { cssColor } from "./colors.js";
import { $, toast } from "./ui.js";

const HEIGHT_KEY = "sane:camera-height", HIDDEN_KEY = "sane:camera-hidden";
const MIN_PX = 90;

export class CameraDock {
  constructor(app) {
    this.app = app;
    this.started = false; // the first frame is on screen: images may load
    this.hidden = localStorage.getItem(HIDDEN_KEY) === "1";
    this.frame = null;
    this.selected = null;
    this.cameraName = null; // the camera shown (the worker's choice until the selection changes)
    this.loading = null; // key of the image asked for last
    this.errors = 0;
  }

  bind() {
    this.el = $("camera");
    this.panel = new CameraPanel($("camera-canvas"), { onClick: (px, e) => this.click(px, e) });
    this.cache = new ImageCache(this.app.api);
    $("camera-select").onchange = (e) => { this.cameraName = e.target.value; e.target.blur(); this.update(); };
    $("btn-camera-points").onclick = () => this.togglePoints();
    $("btn-camera-hide").onclick = () => this.toggleHidden();
    this.bindGrip($("camera-grip"));
    new ResizeObserver(() => this.maybeSharper()).observe($("camera-stage"));
  }

  // The frame's cameras (the API's frame info), [] without images.
  images(frame = this.app.frame) {
    const f = this.app.info && this.app.info.frames.find((x) => x.index === frame);
    return (f && f.images) || [];
  }

  // After the first render: the image of the frame on screen may load now.
  start() {
    this.started = true;
    this.update();
  }

  // Called by app.refresh(): boxes (with previews) and the selected box.
  render(boxes, sel) {
    if (!this.el) return;
    this.boxes = boxes;
    this.sel = sel;
    this.update();
  }

  update() {
    const app = this.app, cams = this.images();
    const shown = cams.length > 0 && app.frame !== undefined;
    this.el.hidden = !shown;
    if (!shown) { this.panel.setCamera(null); return; }
    this.el.classList.toggle("collapsed", this.hidden);
    if (this.el.style.getPropertyValue("--camera-h") === "") this.setHeight(this.defaultHeight(cams[0]));
    const selUid = this.sel ? this.sel.uid : null;
    if (app.frame !== this.frame || selUid !== this.selected) {
      if (selUid !== this.selected || !cams.some((c) => c.camera === this.cameraName)) {
        this.cameraName = bestCamera(cams, this.sel ? this.sel.box : null).camera;
      }
      this.frame = app.frame;
      this.selected = selUid;
    }
    const cam = cams.find((c) => c.camera === this.cameraName) || cams[0];
    this.cameraName = cam.camera;
    this.fillSelect(cams);
    this.panel.setCamera(cam);
    this.panel.setPoints(app.current ? app.current.decoded.positions : null);
    this.panel.setBoxes((this.boxes || []).map((b) => ({ box: b.box, color: cssColor(b.class_name), selected: !!this.sel && b.uid === this.sel.uid,
                                                         dashed: !!b.interpolated, uid: b.uid })));
    if (this.hidden) return;
    this.load(cam);
    this.panel.draw();
    this.el.dataset.drawnBoxes = this.panel.drawnBoxes;
    this.el.dataset.camera = cam.camera;
  }

  fillSelect(cams) {
    const sel = $("camera-select");
    const names = cams.map((c) => c.camera).join("|");
    if (sel.dataset.names !== names) {
      sel.textContent = "";
      for (const c of cams) sel.appendChild(Object.assign(document.createElement("option"), { value: c.camera, textContent: c.camera }));
      sel.dataset.names = names;
    }
    sel.hidden = cams.length < 2;
    sel.value = this.cameraName;
  }

  // The image of the frame on screen at the width the panel needs (from the cache when there).
  load(cam) {
    if (!this.started) return;
    const frame = this.app.frame, width = this.panel.neededWidth();
    if (!width) return;
    const key = `${frame}|${cam.camera}`;
    if (this.loading === `${key}|${width}`) return;
    this.loading = `${key}|${width}`;
    this.cache.get(key, cam.url, width).then((bitmap) => {
      if (this.app.frame !== frame || this.panel.camera !== cam) return; // moved on meanwhile
      this.panel.setImage(bitmap);
      this.panel.draw();
      this.el.dataset.imageWidth = bitmap.width;
      this.prefetchNext(frame, cam.camera, width);
    }).catch((err) => {
      if (this.app.frame !== frame || this.panel.camera !== cam) return;
      this.loading = null;
      this.panel.setImage(null, `No image: ${err.message}`);
      this.panel.draw();
    });
  }

  // The next frame's image of the same camera, for →.
  prefetchNext(frame, name, width) {
    const next = this.images(frame + 1).find((c) => c.camera === name);
    if (next && frame + 1 <= this.app.info.frame_end) this.cache.get(`${frame + 1}|${name}`, next.url, width).catch(() => {});
  }

  // The panel grew (a drag, a wider window): a sharper image when the one shown is too small.
  maybeSharper() {
    if (this.el.hidden || this.hidden || !this.panel.camera) return;
    const img = this.panel.image;
    if (img && img.width < Math.min(this.panel.camera.width, this.panel.neededWidth() * 0.8)) this.load(this.panel.camera);
    this.panel.draw();
  }

  click([u, v], e) {
    const app = this.app;
    const oneclick = app.mode === "oneclick" || app.keys.cHeld;
    const hit = oneclick ? null : this.panel.boxAt(u, v);
    if (hit) { app.select(hit.uid); return; }
    if (!app.features.has("oneclick")) { app.select(null); return; }
    if (app.keys.cHeld) app.keys.cHeldUsed = true;
    e.preventDefault();
    app.tools.imageClickAt(this.cameraName, [u, v]);
  }

  togglePoints() {
    if (!this.images().length) { toast("This frame has no camera image."); return; }
    this.panel.showPoints(!this.panel.pointsOn);
    $("btn-camera-points").classList.toggle("active", this.panel.pointsOn);
    if (this.hidden) this.toggleHidden(); else this.update();
  }

  toggleHidden() {
    if (!this.images().length) { toast("This frame has no camera image."); return; }
    this.hidden = !this.hidden;
    localStorage.setItem(HIDDEN_KEY, this.hidden ? "1" : "0");
    $("btn-camera-hide").firstChild.textContent = this.hidden ? "Show " : "Hide ";
    this.update();
  }

  // A third of the tool's height at most, less where the image is wide (no empty bands).
  defaultHeight(cam) {
    const saved = Number(localStorage.getItem(HEIGHT_KEY));
    if (saved) return saved;
    const views = $("views").getBoundingClientRect(), tool = $("tool").getBoundingClientRect();
    const bar = $("camera-bar").getBoundingClientRect().height || 26;
    return Math.min(tool.height * 0.33, (views.width / cam.width) * cam.height + bar);
  }

  setHeight(px) {
    const tool = $("tool").getBoundingClientRect().height || window.innerHeight;
    const h = Math.round(Math.max(MIN_PX, Math.min(tool * 0.6, px)));
    this.el.style.setProperty("--camera-h", `${h}px`);
    return h;
  }

  // Dragging the panel's top edge changes its height (kept for the next visit).
  bindGrip(grip) {
    grip.addEventListener("pointerdown", (e) => {
      e.preventDefault();
      grip.setPointerCapture(e.pointerId);
      const y0 = e.clientY, h0 = this.el.getBoundingClientRect().height;
      const move = (ev) => { this.setHeight(h0 + y0 - ev.clientY); };
      const up = () => {
        grip.removeEventListener("pointermove", move);
        grip.removeEventListener("pointerup", up);
        localStorage.setItem(HEIGHT_KEY, String(Math.round(this.el.getBoundingClientRect().height)));
      };
      grip.addEventListener("pointermove", move);
      grip.addEventListener("pointerup", up);
    });
  }

  // What the tests read (saneTool.camera()).
  debug() {
    return { shown: !!this.el && !this.el.hidden, collapsed: this.hidden, started: this.started, requests: this.cache ? this.cache.requests : 0,
             cameras: this.images().map((c) => c.camera), ...this.panel.debug() };
  }
}
