// The reviewer's frame view: bird's-eye view (canvas) and 3D (three.js) of one frame's points, every
// worker's boxes in its colour, the consensus (white, green once accepted) with its agreement, and
// the reference on gold frames (red). Points arrive as the compact binary payload (sane/payload.py).
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

import { Api } from "../common/api.js";
import { boxEdges } from "../common/boxes3d.js";
import { footprintContains, footprintCorners, fromBox, handlePoint, wrapYaw } from "../common/geometry.js";
import { decodePayload } from "../common/payload.js";
import { mountCamera } from "./review_camera.js";

const root = document.getElementById("review-viewer");
const bev = document.getElementById("review-bev");
const ctx = bev.getContext("2d");
// The frame view gives up width (down to 560 px) so the box and worker tables keep about 600 px beside
// it at 1440 px; the canvas keeps one canvas pixel per CSS pixel (its drawing buffer is resized, not scaled).
// Tables wider than that (many workers) take more, down to VIEW_FLOOR_PX for the view, so no column is cut.
const PANEL_PX = 600, VIEW_MIN_PX = 560, VIEW_MAX_PX = 900, VIEW_FLOOR_PX = 460;
function setViewWidth(width) {
  if (bev.width !== width) bev.width = width;
  document.documentElement.style.setProperty("--review-view-w", `${width}px`);
}
function fitLayout() {
  const main = document.querySelector("main");
  const pad = main ? parseFloat(getComputedStyle(main).paddingLeft) + parseFloat(getComputedStyle(main).paddingRight) : 0;
  const width = Math.round(Math.max(VIEW_MIN_PX, Math.min(VIEW_MAX_PX, window.innerWidth - pad - 24 - PANEL_PX - 16)));
  setViewWidth(width);
  const panel = document.querySelector(".review-boxes");
  const over = panel ? panel.scrollWidth - panel.clientWidth : 0;
  if (over > 0) setViewWidth(Math.max(VIEW_FLOOR_PX, width - over - 4));
}
fitLayout();
document.getElementById("consensus-table")?.classList.add("js"); // fix rows show for the selected box only
const state = { points: null, data: null, view: { cx: 0, cy: 0, scale: 8 }, selected: null, edit: null };
const EDIT_COLOUR = "#ffb020";
const HANDLE_PX = 9; // how near the heading handle a press must be to turn the box
const api = new Api(); // the page's paths are absolute: the review pages' own URLs (staff session)
const show = (id) => document.getElementById(id)?.checked ?? true;

function toScreen(x, y) {
  // LiDAR x (forward) points up the screen, y (left) to the left
  const v = state.view;
  return [bev.width / 2 - (y - v.cy) * v.scale, bev.height / 2 - (x - v.cx) * v.scale];
}

function toWorld(px, py) {
  const v = state.view;
  return [v.cx + (bev.height / 2 - py) / v.scale, v.cy + (bev.width / 2 - px) / v.scale];
}

function drawBox(b, colour, width, dash = []) {
  const pts = footprintCorners(b).map(([x, y]) => toScreen(x, y));
  ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash);
  ctx.beginPath();
  pts.forEach(([px, py], i) => (i ? ctx.lineTo(px, py) : ctx.moveTo(px, py)));
  ctx.closePath(); ctx.stroke();
  const [hx, hy] = fromBox(b, b[3] / 2, 0, 0);
  const [fx, fy] = toScreen(hx, hy);
  const [cx, cy] = toScreen(b[0], b[1]);
  ctx.beginPath(); ctx.moveTo(cx, cy); ctx.lineTo(fx, fy); ctx.stroke();
  ctx.setLineDash([]);
}

function drawBev() {
  const { data, points } = state;
  ctx.fillStyle = "#000"; ctx.fillRect(0, 0, bev.width, bev.height);
  let drawn = { points: 0, workers: 0, consensus: 0, reference: 0 };
  if (points && show("show-points")) {
    const img = ctx.getImageData(0, 0, bev.width, bev.height), px = img.data;
    const xyz = points.positions;
    for (let i = 0; i < points.count; i++) {
      const [sx, sy] = toScreen(xyz[3 * i], xyz[3 * i + 1]);
      const ix = sx | 0, iy = sy | 0;
      if (ix < 0 || iy < 0 || ix >= bev.width || iy >= bev.height) continue;
      const z = xyz[3 * i + 2], g = Math.max(60, Math.min(255, 140 + 60 * z)) | 0, k = 4 * (iy * bev.width + ix);
      px[k] = g; px[k + 1] = g; px[k + 2] = g; px[k + 3] = 255; drawn.points++;
    }
    ctx.putImageData(img, 0, 0);
  }
  if (!data) return drawn;
  if (show("show-reference")) for (const r of data.reference) { drawBox(r.box, "#ff4040", 1.5, [4, 3]); drawn.reference++; }
  if (show("show-workers")) for (const w of data.workers) for (const b of w.boxes) { drawBox(b.box, w.colour, 1); drawn.workers++; }
  if (show("show-consensus")) {
    ctx.font = "12px system-ui, sans-serif";
    for (const c of data.consensus) {
      const colour = c.accepted ? "#59e07a" : c.in_result ? "#ffffff" : "#8a8f96";
      const editing = state.edit && state.edit.id === c.id;
      drawBox(c.box, colour, c.id === state.selected ? 3.5 : 2, editing ? [2, 4] : []);
      if (editing) drawDraft(state.edit.box);
      const [tx, ty] = toScreen(c.box[0], c.box[1]);
      ctx.fillStyle = colour;
      ctx.fillText(`${Math.round(100 * c.agreement)}% ${c.class}`, tx + 8, ty - 8);
      drawn.consensus++;
    }
  }
  for (const [k, v] of Object.entries(drawn)) root.dataset[`drawn${k[0].toUpperCase()}${k.slice(1)}`] = v;
  if (camera) camera.draw();
  return drawn;
}

function headingHandle(b) {
  return toScreen(...handlePoint(b));
}

function drawDraft(b) {
  drawBox(b, EDIT_COLOUR, 2.5);
  const [hx, hy] = headingHandle(b);
  ctx.fillStyle = EDIT_COLOUR;
  ctx.beginPath(); ctx.arc(hx, hy, 5, 0, 2 * Math.PI); ctx.fill();
}

function fitView() {
  // before QA there is no consensus: the submitted boxes say where to look
  const boxes = [...state.data.consensus, ...state.data.reference, ...state.data.workers.flatMap((w) => w.boxes)]
    .map((b) => b.box);
  if (!boxes.length) { state.view = { cx: 15, cy: 0, scale: bev.height / 60 }; return; }
  const xs = boxes.map((b) => b[0]), ys = boxes.map((b) => b[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const span = Math.max(x1 - x0 + 16, (y1 - y0 + 16) * bev.height / bev.width, 20);
  state.view = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, scale: bev.height / span };
}

// Scroll the box list (not the page) to the row: the canvas must stay under the reviewer's mouse.
function showRow(tr) {
  const panel = tr.closest(".review-boxes");
  if (!panel) return;
  const pr = panel.getBoundingClientRect(), rr = tr.getBoundingClientRect();
  if (rr.top < pr.top || rr.bottom > pr.bottom) panel.scrollTop += rr.top - pr.top - panel.clientHeight / 3;
}

function select(id) {
  if (state.edit && state.edit.id !== id) discardEdit(false);
  state.selected = id;
  document.querySelectorAll("#consensus-table tr[data-box-id]").forEach((tr) => {
    const on = Number(tr.dataset.boxId) === id;
    tr.classList.toggle("selected", on);
    const fix = document.querySelector(`#consensus-table tr.fix-row[data-fix-for="${tr.dataset.boxId}"]`);
    fix?.classList.toggle("shown", on);
    if (on) { fix?.querySelector("details")?.setAttribute("open", ""); showRow(tr); }
  });
  root.dataset.selected = id ?? "";
  drawBev(); draw3d();
}

// --- editing the selected consensus box --------------------------------------------------------
// A drag moves the selected box, its handle turns it, Shift+click on a worker's box copies that
// box; the fix form below shows the numbers as they change and "save fix" stores them (the same
// form a reviewer can type into). Esc puts the box back.
const GEOMETRY = ["x", "y", "z", "length", "width", "height", "yaw"];
const fixForm = (id) => document.querySelector(`form.fix-form[data-box-id="${id}"]`);
// by selector, not form.elements[name]: form.elements.length is the number of controls
const field = (form, name) => form.querySelector(`[name="${name}"]`);

function selectedConsensus() {
  return state.data && state.selected !== null ? state.data.consensus.find((c) => c.id === state.selected) : null;
}

function startEdit(c) {
  if (!state.edit || state.edit.id !== c.id) state.edit = { id: c.id, box: c.box.slice() };
  return state.edit;
}

function setDraft(box, className = null) {
  const c = selectedConsensus();
  if (!c) return;
  const edit = startEdit(c);
  edit.box = box.slice();
  edit.box[6] = wrapYaw(edit.box[6]);
  const form = fixForm(c.id);
  if (form) {
    form.closest("details")?.setAttribute("open", "");
    form.closest("tr.fix-row")?.classList.add("shown");
    GEOMETRY.forEach((name, k) => { field(form, name).value = edit.box[k].toFixed(4); });
    if (className && [...field(form, "class_name").options].some((o) => o.value === className)) {
      field(form, "class_name").value = className;
    }
  }
  root.dataset.editing = c.id;
  drawBev();
  if (!drag) draw3d(); // after a drag, once, on release (the 3D view rebuilds its points)
}

function discardEdit(redraw = true) {
  const c = state.edit && state.data.consensus.find((x) => x.id === state.edit.id);
  const form = c && fixForm(c.id);
  if (form) GEOMETRY.forEach((name, k) => { field(form, name).value = c.box[k].toFixed(4); });
  state.edit = null;
  delete root.dataset.editing;
  if (redraw) { drawBev(); draw3d(); }
}

// typing in the fix form moves the draft too
document.querySelectorAll("form.fix-form").forEach((form) => form.addEventListener("input", () => {
  const id = Number(form.dataset.boxId);
  const values = GEOMETRY.map((name) => Number(field(form, name).value));
  if (values.some((v) => !Number.isFinite(v))) return;
  if (state.selected !== id) select(id);
  const c = selectedConsensus();
  if (c) { startEdit(c).box = values; root.dataset.editing = id; drawBev(); draw3d(); }
}));

// --- interaction -----------------------------------------------------------------------------------
let drag = null;
bev.addEventListener("mousedown", (e) => {
  const c = selectedConsensus();
  const [wx, wy] = toWorld(e.offsetX, e.offsetY);
  let kind = "pan";
  if (c) {
    const box = state.edit && state.edit.id === c.id ? state.edit.box : c.box;
    const [hx, hy] = headingHandle(box);
    if (Math.hypot(e.offsetX - hx, e.offsetY - hy) <= HANDLE_PX) kind = "turn";
    else if (footprintContains(box, wx, wy) && !e.shiftKey) kind = "move";
  }
  drag = { x: e.offsetX, y: e.offsetY, wx, wy, moved: false, kind };
  bev.classList.add("dragging");
});
window.addEventListener("mouseup", (e) => {
  bev.classList.remove("dragging");
  if (drag && drag.moved && drag.kind !== "pan") draw3d();
  if (drag && !drag.moved && e.target === bev && state.data) {
    const [x, y] = toWorld(e.offsetX, e.offsetY);
    const worker = e.shiftKey && selectedConsensus() && state.data.workers.flatMap((w) => w.boxes).find((b) => footprintContains(b.box, x, y));
    if (worker) setDraft(worker.box, worker.class);
    else if (drag.kind === "pan") {
      const hit = state.data.consensus.find((c) => footprintContains(c.box, x, y));
      select(hit ? hit.id : null);
    }
  }
  drag = null;
});
bev.addEventListener("mousemove", (e) => {
  if (!drag) return;
  const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
  if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
  if (!drag.moved) return;
  const c = selectedConsensus();
  if (drag.kind !== "pan" && c) {
    const box = (state.edit && state.edit.id === c.id ? state.edit.box : c.box).slice();
    const [wx, wy] = toWorld(e.offsetX, e.offsetY);
    if (drag.kind === "move") { box[0] += wx - drag.wx; box[1] += wy - drag.wy; }
    else box[6] = Math.atan2(wy - box[1], wx - box[0]);
    drag.wx = wx; drag.wy = wy;
    setDraft(box);
  } else {
    state.view.cy += dx / state.view.scale; state.view.cx += dy / state.view.scale;
    drawBev();
  }
  drag.x = e.offsetX; drag.y = e.offsetY;
});
window.addEventListener("keydown", (e) => {
  if (e.key === "Escape" && state.edit && !e.target.closest?.("input, select, textarea")) discardEdit();
});
bev.addEventListener("wheel", (e) => {
  e.preventDefault();
  const [wx, wy] = toWorld(e.offsetX, e.offsetY);
  state.view.scale *= e.deltaY < 0 ? 1.15 : 1 / 1.15;
  const [nx, ny] = toWorld(e.offsetX, e.offsetY);
  state.view.cx += wx - nx; state.view.cy += wy - ny; drawBev();
}, { passive: false });
for (const id of ["show-points", "show-workers", "show-consensus", "show-reference"]) {
  document.getElementById(id)?.addEventListener("change", () => { drawBev(); draw3d(); });
}
document.querySelectorAll("#consensus-table tr[data-box-id]").forEach((tr) =>
  tr.addEventListener("click", (e) => { if (!e.target.closest("form, details")) select(Number(tr.dataset.boxId)); }));

// --- 3D view ---------------------------------------------------------------------------------------
const holder = document.getElementById("review-3d");
let three = null, camera = null;
function setup3d() {
  if (!holder || !window.WebGLRenderingContext) return null;
  try {
    const renderer = new THREE.WebGLRenderer({ antialias: true });
    renderer.setSize(holder.clientWidth, holder.clientHeight);
    holder.appendChild(renderer.domElement);
    const scene = new THREE.Scene();
    const camera = new THREE.PerspectiveCamera(55, holder.clientWidth / holder.clientHeight, 0.1, 500);
    camera.up.set(0, 0, 1);
    const controls = new OrbitControls(camera, renderer.domElement);
    controls.addEventListener("change", () => renderer.render(scene, camera));
    return { renderer, scene, camera, controls, groups: [] };
  } catch (err) {
    holder.textContent = `3D view unavailable (${err.message})`;
    return null;
  }
}

function boxLines(b, colour) {
  return boxEdges(b, new THREE.LineBasicMaterial({ color: colour }));
}

function draw3d() {
  if (!three || !state.data) return;
  for (const g of three.groups) three.scene.remove(g);
  three.groups = [];
  const add = (o) => { three.scene.add(o); three.groups.push(o); };
  if (state.points && show("show-points")) {
    const geom = new THREE.BufferGeometry();
    geom.setAttribute("position", new THREE.BufferAttribute(state.points.positions, 3));
    add(new THREE.Points(geom, new THREE.PointsMaterial({ size: 0.05, color: 0x9aa4ad })));
  }
  if (show("show-reference")) for (const r of state.data.reference) add(boxLines(r.box, 0xff4040));
  if (show("show-workers")) for (const w of state.data.workers) for (const b of w.boxes) add(boxLines(b.box, w.colour));
  if (show("show-consensus")) for (const c of state.data.consensus) add(boxLines(c.box, c.accepted ? 0x59e07a : 0xffffff));
  if (state.edit) add(boxLines(state.edit.box, 0xffb020));
  three.renderer.render(three.scene, three.camera);
}

function aim3d() {
  if (!three) return;
  const focus = state.data.consensus.find((c) => c.id === state.selected) ?? state.data.consensus[0];
  const [x, y, z] = focus ? focus.box : [state.view.cx, state.view.cy, 0];
  three.controls.target.set(x, y, z);
  three.camera.position.set(x - 14, y - 10, z + 9);
  three.controls.update();
}

// The workers' toggle says how many boxes it shows, and cannot be ticked for nothing.
function labelWorkersToggle() {
  const box = document.getElementById("show-workers");
  if (!box) return;
  const n = state.data.workers.reduce((k, w) => k + w.boxes.length, 0);
  box.disabled = n === 0;
  box.closest("label").title = n ? `${n} box(es) of ${state.data.workers.length} submitted assignment(s) on this frame`
    : "no submitted assignment has a box on this frame";
  const count = document.getElementById("workers-count");
  if (count) count.textContent = ` (${n})`;
}

async function main() {
  try {
    state.data = await api.get(root.dataset.frameUrl);
    labelWorkersToggle();
    fitView(); drawBev();
    const { buffer } = await api.points(root.dataset.pointsUrl);
    state.points = await decodePayload(buffer);
    root.dataset.points = state.points.count;
    drawBev();
    three = setup3d();
    if (three) { aim3d(); draw3d(); }
    camera = mountCamera(api, () => state, show); // the camera image (if any) after the points
    document.body.dataset.reviewReady = "1";
  } catch (err) {
    root.dataset.error = err.message;
    document.body.dataset.reviewReady = "error";
    console.error(err);
  }
}

window.saneReview = { state, toScreen, headingHandle, select, drawBev, camera: () => (camera && camera.panel ? camera.panel.debug() : null) };
main();
