// The four views over one three.js scene and one WebGL canvas: a 3D perspective view, the
// bird's-eye view of the frame, and side and front views of the selected box (orthographic
// cameras that cut a thin slab around the box, so only its points show). Renders on demand only.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

import { HEADING, placeBox, UNIT_EDGES, UNIT_FILL } from "../common/boxes3d.js";
import { fromBox, handlePoint, toBox } from "../common/geometry.js";
import { classColor, HIGHLIGHT, pointColors } from "./colors.js";
import { BoxLabels } from "./labels.js";

const PROPOSAL_COLOR = 0xc3cad3; // light grey: no class has it
const SLAB_MARGIN = 0.4; // metres of points beside the box the side and front views keep
// An interpolated box (filled between keyframes, not yet checked) is drawn with dashed edges.
const DASHED_EDGES = (() => { const l = new THREE.LineSegments(UNIT_EDGES.clone()); l.computeLineDistances(); return l.geometry; })();

export class Viewer {
  constructor(container, canvas, els) {
    this.container = container;
    this.canvas = canvas;
    this.els = els;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(0x0b0f14, 1);
    this.renderer.setScissorTest(true);
    this.scene = new THREE.Scene();
    this.boxGroup = new THREE.Group();
    this.proposalGroup = new THREE.Group();
    this.trackGroup = new THREE.Group(); // track proposals (the auto tool)
    this.helperGroup = new THREE.Group();
    this.scene.add(this.boxGroup, this.proposalGroup, this.trackGroup, this.helperGroup);
    this.materials = new Map();
    this.points = null;
    this.pointSize = 2;
    this.colorMode = "height";
    this.highlighted = [];
    this.selectedBox = null;
    this.renderCallbacks = [];
    this.pending = false;

    const main = new THREE.PerspectiveCamera(55, 1, 0.1, 600);
    main.up.set(0, 0, 1);
    main.position.set(-14, 0, 11);
    const bev = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 1000);
    bev.up.set(1, 0, 0);
    bev.position.set(20, 0, 300);
    bev.lookAt(20, 0, 0);
    const side = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 200);
    const front = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 200);
    side.up.set(0, 0, 1);
    front.up.set(0, 0, 1);
    this.cameras = { main, bev, side, front };
    this.bevHalf = 30; // metres from the centre to the top edge at zoom 1
    this.boxZoom = { side: 1, front: 1 };
    this.controls = new OrbitControls(main, els.main);
    this.controls.target.set(14, 0, -1);
    this.controls.enableDamping = false;
    this.controls.zoomSpeed = 1.2;
    this.controls.addEventListener("change", () => this.requestRender());
    main.lookAt(this.controls.target);

    this.labels = new BoxLabels(els.main);
    this.trackLabels = new BoxLabels(els.main);

    this.raycaster = new THREE.Raycaster();
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  resize() {
    const r = this.container.getBoundingClientRect();
    this.renderer.setSize(Math.max(1, r.width), Math.max(1, r.height), false);
    this.canvas.style.width = r.width + "px";
    this.canvas.style.height = r.height + "px";
    this.updateCameras();
    this.requestRender();
  }

  rect(name) { return this.els[name].getBoundingClientRect(); }

  aspect(name) {
    const r = this.rect(name);
    return r.height > 0 ? r.width / r.height : 1;
  }

  updateCameras() {
    const main = this.cameras.main;
    main.aspect = this.aspect("main");
    main.updateProjectionMatrix();
    const bev = this.cameras.bev, a = this.aspect("bev");
    bev.left = -this.bevHalf * a; bev.right = this.bevHalf * a; bev.top = this.bevHalf; bev.bottom = -this.bevHalf;
    bev.updateProjectionMatrix();
    this.fitBoxViews();
  }

  // --- points ------------------------------------------------------------------------------

  setFrame(decoded) {
    if (this.points) {
      this.scene.remove(this.points);
      this.points.geometry.dispose();
    }
    this.decoded = decoded;
    const geom = new THREE.BufferGeometry();
    geom.setAttribute("position", new THREE.BufferAttribute(decoded.positions, 3));
    this.baseColors = new Uint8Array(decoded.count * 3);
    this.colors = new Uint8Array(decoded.count * 3);
    geom.setAttribute("color", new THREE.BufferAttribute(this.colors, 3, true));
    geom.computeBoundingSphere();
    const mat = new THREE.PointsMaterial({ size: this.pointSize, vertexColors: true, sizeAttenuation: false });
    this.points = new THREE.Points(geom, mat);
    this.scene.add(this.points);
    this.highlighted = [];
    this.recolor();
  }

  setPointSize(size) {
    this.pointSize = size;
    if (this.points) this.points.material.size = size;
    this.requestRender();
  }

  setColorMode(mode) {
    this.colorMode = mode;
    this.recolor();
  }

  recolor() {
    if (!this.decoded) return;
    this.colors.set(pointColors(this.decoded, this.colorMode, this.baseColors));
    for (const i of this.highlighted) this.colors.set(HIGHLIGHT, 3 * i);
    this.points.geometry.attributes.color.needsUpdate = true;
    this.requestRender();
  }

  // Recolour the points of the selected box (the paper's object recolouring).
  highlight(indices) {
    if (!this.points) return;
    for (const i of this.highlighted) {
      this.colors[3 * i] = this.baseColors[3 * i];
      this.colors[3 * i + 1] = this.baseColors[3 * i + 1];
      this.colors[3 * i + 2] = this.baseColors[3 * i + 2];
    }
    this.highlighted = indices;
    for (const i of indices) this.colors.set(HIGHLIGHT, 3 * i);
    this.points.geometry.attributes.color.needsUpdate = true;
    this.requestRender();
  }

  // --- boxes -------------------------------------------------------------------------------

  material(kind, color, opacity = 1) {
    const key = `${kind}:${color}:${opacity}`;
    if (!this.materials.has(key)) {
      const m = kind === "fill"
        ? new THREE.MeshBasicMaterial({ color, transparent: true, opacity, depthWrite: false, side: THREE.DoubleSide })
        : kind === "dash" ? new THREE.LineDashedMaterial({ color, transparent: opacity < 1, opacity, dashSize: 0.12, gapSize: 0.1 })
          : new THREE.LineBasicMaterial({ color, transparent: opacity < 1, opacity });
      this.materials.set(key, m);
    }
    return this.materials.get(key);
  }

  boxObject(b, { color, selected = false, locked = false, dim = false, interpolated = false }) {
    const g = new THREE.Group();
    const lineColor = selected ? 0xffffff : color;
    const opacity = dim ? 0.55 : locked ? 0.7 : 1;
    g.add(interpolated ? new THREE.LineSegments(DASHED_EDGES, this.material("dash", lineColor, opacity))
      : new THREE.LineSegments(UNIT_EDGES, this.material("line", lineColor, opacity)));
    g.add(new THREE.LineSegments(HEADING, this.material("line", lineColor, opacity)));
    const fill = new THREE.Mesh(UNIT_FILL, this.material("fill", color, selected ? 0.16 : locked ? 0.1 : 0.05));
    g.add(fill);
    return { group: placeBox(g, b), fill };
  }

  // boxes: [{uid, box, class_name, locked, track_id}]; one of them may be selected.
  setBoxes(boxes, selectedUid) {
    this.boxGroup.clear();
    this.helperGroup.clear();
    this.fills = [];
    this.currentBoxes = boxes;
    this.selectedBox = null;
    for (const b of boxes) {
      const selected = b.uid === selectedUid;
      const { group, fill } = this.boxObject(b.box, { color: classColor(b.class_name), selected, locked: b.locked,
                                                      interpolated: !!b.interpolated });
      group.userData.interpolated = !!b.interpolated;
      fill.userData.uid = b.uid;
      this.fills.push(fill);
      this.boxGroup.add(group);
      if (selected) this.selectedBox = b;
    }
    if (this.selectedBox) this.addRotateHandle(this.selectedBox.box);
    if (this.preview) this.helperGroup.add(this.boxObject(this.preview, { color: 0xffe066 }).group);
    this.labels.sync(boxes, selectedUid);
    this.fitBoxViews();
    this.requestRender();
  }

  addRotateHandle(b) {
    const [hx, hy] = this.rotateHandle(b);
    const ring = new THREE.Mesh(new THREE.RingGeometry(0.16, 0.3, 20), this.material("fill", 0xffffff, 0.9));
    ring.position.set(hx, hy, b[2] + b[5] / 2);
    const front = fromBox(b, b[3] / 2, 0, b[5] / 2);
    const stem = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(...front), new THREE.Vector3(hx, hy, b[2] + b[5] / 2)]);
    this.helperGroup.add(ring, new THREE.Line(stem, this.material("line", 0xffffff, 0.9)));
  }

  rotateHandle(b) { return handlePoint(b); }

  setPreview(box) {
    this.preview = box;
    if (this.currentBoxes) this.setBoxes(this.currentBoxes, this.selectedBox && this.selectedBox.uid);
  }

  // Proposals: light grey edges over a grey fill (the boxes have their class's colour), the
  // highlighted one white with a brighter fill.
  setProposals(list, highlightId) {
    this.proposalGroup.clear();
    for (const p of list || []) {
      const on = p.id === highlightId;
      const mat = this.material("line", on ? 0xffffff : PROPOSAL_COLOR, 1);
      const g = new THREE.Group().add(new THREE.LineSegments(UNIT_EDGES, mat), new THREE.LineSegments(HEADING, mat),
                                      new THREE.Mesh(UNIT_FILL, this.material("fill", on ? 0xffffff : PROPOSAL_COLOR, on ? 0.3 : 0.14)));
      this.proposalGroup.add(placeBox(g, p.box));
    }
    this.requestRender();
  }

  // Track proposals: edges and a heading in the colour of their confidence over a fill of it, a label
  // with class and confidence; the highlighted one white with a brighter fill. [{key, box, color, label}]
  setTrackProposals(list, highlightKey) {
    this.trackGroup.clear();
    for (const t of list || []) {
      const on = t.key === highlightKey;
      const mat = this.material("line", on ? 0xffffff : t.color, 1);
      const g = new THREE.Group().add(new THREE.LineSegments(UNIT_EDGES, mat), new THREE.LineSegments(HEADING, mat),
                                      new THREE.Mesh(UNIT_FILL, this.material("fill", t.color, on ? 0.35 : 0.18)));
      this.trackGroup.add(placeBox(g, t.box));
    }
    this.trackLabels.sync((list || []).map((t) => ({ uid: `track:${t.key}`, box: t.box, label: t.label, color: t.color })),
                          highlightKey === null ? null : `track:${highlightKey}`);
    this.requestRender();
  }

  // Pans the bird's-eye view onto a box that is outside it (the zoom stays).
  reveal(b) {
    if (this.project("bev", b[0], b[1], b[2]).inside) return;
    const bev = this.cameras.bev;
    bev.position.set(b[0], b[1], 300);
    bev.lookAt(b[0], b[1], 0);
    bev.updateProjectionMatrix();
    this.requestRender();
  }

  // --- cameras of the box views ---------------------------------------------------------------

  fitBoxViews() {
    const b = this.selectedBox && this.selectedBox.box;
    this.els.side.classList.toggle("empty", !b);
    this.els.front.classList.toggle("empty", !b);
    if (!b || this.freezeBoxViews) return;
    const D = 60;
    const setup = (cam, name, dir, depthHalf, horizHalf) => {
      const [cx, cy, cz] = [b[0], b[1], b[2]];
      cam.position.set(cx - dir[0] * D, cy - dir[1] * D, cz);
      cam.lookAt(cx, cy, cz);
      cam.near = D - depthHalf - SLAB_MARGIN;
      cam.far = D + depthHalf + SLAB_MARGIN;
      const a = this.aspect(name);
      const vert = b[5] * 0.75 + 0.8, horiz = horizHalf * 1.35 + 0.8;
      const H = Math.max(vert, horiz / a);
      cam.left = -H * a; cam.right = H * a; cam.top = H; cam.bottom = -H;
      cam.zoom = this.boxZoom[name];
      cam.updateProjectionMatrix();
    };
    const c = Math.cos(b[6]), s = Math.sin(b[6]);
    setup(this.cameras.side, "side", [-s, c], b[4] / 2, b[3] / 2); // looking along the box's +y: length across
    setup(this.cameras.front, "front", [c, s], b[3] / 2, b[4] / 2); // looking along the heading: width across
  }

  focus(b) {
    const t = new THREE.Vector3(b[0], b[1], b[2]);
    const cam = this.cameras.main;
    const offset = cam.position.clone().sub(this.controls.target);
    const dist = Math.max(6, Math.max(b[3], b[4]) * 2.5);
    offset.setLength(dist);
    this.controls.target.copy(t);
    cam.position.copy(t).add(offset);
    cam.lookAt(t);
    this.controls.update();
    const bev = this.cameras.bev;
    bev.position.set(b[0], b[1], 300);
    bev.lookAt(b[0], b[1], 0);
    bev.zoom = Math.max(1, this.bevHalf / Math.max(6, b[3] * 2.5));
    bev.updateProjectionMatrix();
    this.requestRender();
  }

  // --- screen <-> world ------------------------------------------------------------------------

  ndc(name, clientX, clientY) {
    const r = this.rect(name);
    return new THREE.Vector2(((clientX - r.left) / r.width) * 2 - 1, -((clientY - r.top) / r.height) * 2 + 1);
  }

  // A world point under the pointer in an orthographic view (on the camera's plane).
  unproject(name, clientX, clientY) {
    const n = this.ndc(name, clientX, clientY);
    return new THREE.Vector3(n.x, n.y, 0).unproject(this.cameras[name]);
  }

  project(name, x, y, z) {
    const v = new THREE.Vector3(x, y, z).project(this.cameras[name]);
    const r = this.rect(name);
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height, inside: Math.abs(v.x) <= 1 && Math.abs(v.y) <= 1 && v.z < 1 };
  }

  metresPerPixel(name) {
    const cam = this.cameras[name];
    return (cam.right - cam.left) / cam.zoom / Math.max(1, this.rect(name).width);
  }

  // Box-local 2D coordinates under the pointer in the side ([lx, lz]) or front ([ly, lz]) view.
  boxViewCoords(name, box, clientX, clientY) {
    const w = this.unproject(name, clientX, clientY);
    const [lx, ly, lz] = toBox(box, w.x, w.y, w.z);
    return name === "side" ? [lx, lz] : [ly, lz];
  }

  pickPoint3D(clientX, clientY) {
    if (!this.points) return null;
    const cam = this.cameras.main;
    this.raycaster.setFromCamera(this.ndc("main", clientX, clientY), cam);
    const dist = cam.position.distanceTo(this.controls.target);
    this.raycaster.params.Points.threshold = Math.max(0.05, dist * 0.006);
    const hits = this.raycaster.intersectObject(this.points, false);
    if (!hits.length) return null;
    const p = this.decoded.positions, i = hits[0].index;
    return [p[3 * i], p[3 * i + 1], p[3 * i + 2]];
  }

  pickBox3D(clientX, clientY) {
    if (!this.fills || !this.fills.length) return null;
    this.raycaster.setFromCamera(this.ndc("main", clientX, clientY), this.cameras.main);
    const hits = this.raycaster.intersectObjects(this.fills, false);
    return hits.length ? hits[0].object.userData.uid : null;
  }

  // --- rendering -------------------------------------------------------------------------------

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => { this.pending = false; this.renderNow(); });
  }

  renderNow() {
    const canvasRect = this.canvas.getBoundingClientRect();
    const r = this.renderer;
    const H = canvasRect.height;
    r.setScissor(0, 0, canvasRect.width, H);
    r.setViewport(0, 0, canvasRect.width, H);
    r.clear();
    for (const name of ["main", "bev", "side", "front"]) {
      const e = this.rect(name);
      if (e.width <= 1 || e.height <= 1) continue;
      const left = e.left - canvasRect.left, bottom = H - (e.bottom - canvasRect.top);
      r.setViewport(left, bottom, e.width, e.height);
      r.setScissor(left, bottom, e.width, e.height);
      if ((name === "side" || name === "front") && !this.selectedBox) {
        r.clear();
        continue;
      }
      this.proposalGroup.visible = name === "main" || name === "bev";
      this.trackGroup.visible = name === "main" || name === "bev";
      this.helperGroup.visible = name === "main" || name === "bev";
      r.render(this.scene, this.cameras[name]);
    }
    this.labels.place(this.cameras.main, this.rect("main"));
    this.trackLabels.place(this.cameras.main, this.rect("main"));
    const callbacks = this.renderCallbacks;
    this.renderCallbacks = [];
    for (const fn of callbacks) fn(performance.now());
  }

  // Resolves after the next frame is drawn.
  nextRender() {
    return new Promise((resolve) => { this.renderCallbacks.push(resolve); this.requestRender(); });
  }
}
