// The annotation tool: frames, boxes, modes, keys, undo/redo, autosave, one-click, tracking, submit.
//
// Every change of a box goes through write(): the local store shows it at once, the sync queue
// saves it (versioned, retried, kept across a tab close), and the history can undo it.

import { ApiError, Api, NetworkError } from "./api.js";
import { contains, footprintsOverlap, fromBox, PointIndex, wrapYaw } from "./geometry.js";
import { actionFor, hintLine, HOTKEYS } from "./hotkeys.js";
import { Interactions } from "./interact.js";
import { decodePayload } from "./payload.js";
import { BoxStore, History, newUid, sameState, stateOf } from "./store.js";
import { SyncQueue } from "./sync.js";
import { cssColor, Viewer } from "./viewer.js";

const STEP = 0.05; // metres per key press
const TURN = Math.PI / 180; // one degree
const PROPOSAL_MIN_POINTS = 40;
const PROPOSAL_MAX_SHOWN = 30;
const $ = (id) => document.getElementById(id);

export class App {
  constructor(cfg) {
    this.cfg = cfg;
    this.api = new Api(cfg);
    this.store = new BoxStore();
    this.history = new History(500, `sane:history:v1:${cfg.assignment}`); // kept across reloads
    this.frames = new Map(); // index -> {decoded, index, bytes}
    this.proposals = new Map(); // frame index -> list
    this.mode = "select";
    this.selectedUid = null;
    this.previews = new Map(); // uid -> box while dragging
    this.visited = new Set();
    this.readOnly = false;
    this.lastClass = null;
    this.lastActivity = 0;
    this.metrics = { payload_bytes: {}, first_render_ms: null, oneclick_ms: [], oneclick_fetch_ms: [], oneclick_wait_ms: [],
                     oneclick_server_ms: [] };
    let resolveReady;
    this.ready = new Promise((r) => { resolveReady = r; });
    this.resolveReady = resolveReady;
  }

  // --- start ---------------------------------------------------------------------------------

  async start() {
    const topbar = document.querySelector(".topbar");
    const placeTool = () => document.documentElement.style.setProperty("--top", `${topbar.offsetHeight}px`);
    new ResizeObserver(placeTool).observe(topbar);
    placeTool();
    this.viewer = new Viewer($("views"), $("gl"), { main: $("view-main"), bev: $("view-bev"), side: $("view-side"), front: $("view-front") });
    this.interactions = new Interactions(this);
    this.sync = new SyncQueue(this.api, this.cfg.assignment, {
      onResult: (r, op) => this.onSyncResult(r, op),
      onStatus: (s) => this.showSaveStatus(s),
      onFatal: (msg) => this.setReadOnly(`Saving is refused: ${msg}`),
    });
    this.bindUi();
    this.info = await this.retrying(() => this.api.get(""));
    this.features = new Set(this.info.features);
    this.settings = { ...this.info.settings };
    this.ontology = this.info.ontology;
    this.lastClass = this.ontology.includes("Car") ? "Car" : this.ontology[0];
    for (const i of this.info.visited_frames) this.visited.add(i);
    const boxes = await this.retrying(() => this.api.get("boxes/?deleted=1"));
    this.store.load(boxes);
    this.replayQueue();
    this.history.restore(this.store); // undo reaches back past a reload, unless the boxes changed elsewhere
    if (!this.info.writable) this.setReadOnly(`This assignment is ${this.info.status.replace("_", " ")}: you can look, not change.`);
    this.applySettings();
    this.buildStaticUi();
    this.watchTabs();
    const start = this.info.last_frame ?? this.info.frame_start;
    await this.showFrame(start);
    await this.viewer.nextRender();
    this.metrics.first_render_ms = performance.now();
    if (!localStorage.getItem("sane:help-seen")) { this.openHelp(); localStorage.setItem("sane:help-seen", "1"); }
    this.resolveReady(this.metrics);
    this.sync.flush();
  }

  async retrying(fn) {
    for (let attempt = 0; ; attempt++) {
      try { return await fn(); } catch (err) {
        if (err instanceof ApiError) { this.fatal(err.message); throw err; }
        this.showSaveStatus({ pending: this.sync.pending(), error: "offline", failures: 1 });
        await new Promise((r) => setTimeout(r, Math.min(10000, 1000 * 2 ** attempt)));
      }
    }
  }

  fatal(message) {
    $("save-status").textContent = message;
    $("save-status").className = "save-status bad";
    this.toast(message, "error", 15000);
  }

  // Writes queued by an earlier page (closed tab, lost network) are shown on top of the server's
  // boxes and sent again; the server answers a write it already stored from what it stored.
  replayQueue() {
    for (const op of this.sync.ops) {
      const server = this.store.get(op.uid);
      this.store.put(op.uid, { ...(server ? stateOf(server) : {}), ...op.state }, op.result);
    }
    if (this.sync.ops.length) this.toast(`${this.sync.ops.length} unsaved change(s) from your last visit restored; saving them now.`);
  }

  // --- frames --------------------------------------------------------------------------------

  frameInfo(index) { return this.info.frames.find((f) => f.index === index); }

  async loadFrame(index) {
    if (this.frames.has(index)) return this.frames.get(index);
    const f = this.frameInfo(index);
    const promise = (async () => {
      const { buffer, bytes } = await this.api.points(f.points_url);
      const decoded = await decodePayload(buffer);
      this.metrics.payload_bytes[index] = bytes;
      const pts = decoded.positions;
      const zs = [];
      for (let i = 2; i < pts.length; i += 3 * 37) zs.push(pts[i]);
      zs.sort((a, b) => a - b);
      return { decoded, index: new PointIndex(pts, 1.0), bytes, ground: zs.length ? zs[Math.floor(zs.length * 0.1)] : -1.7 };
    })();
    this.frames.set(index, promise);
    try { return await promise; } catch (err) { this.frames.delete(index); throw err; }
  }

  async showFrame(index) {
    this.busy(`Loading frame ${index}…`);
    let data;
    try {
      data = await this.loadFrame(index);
    } catch (err) {
      this.busy(null);
      this.toast(err instanceof NetworkError ? "Offline: this frame is not loaded yet. Try again when back online." : `Cannot load frame ${index}: ${err.message}`, "error");
      return false;
    }
    this.busy(null);
    this.frame = index;
    this.current = data;
    this.viewer.setFrame(data.decoded);
    if (this.selectedUid && this.store.get(this.selectedUid)?.frame !== index) {
      const old = this.store.get(this.selectedUid);
      const same = old && this.store.byTrack(index, old.track_id);
      this.selectedUid = same ? same.uid : null;
    }
    this.visited.add(index);
    this.sync.addEvent("frame_view", { frame: index, data: { points: data.decoded.count, bytes: data.bytes } });
    this.refresh();
    this.updateFrameUi();
    this.loadProposals(index);
    for (const k of [...this.frames.keys()]) if (Math.abs(k - index) > 2) this.frames.delete(k);
    const next = index + 1;
    if (next <= this.info.frame_end && !this.frames.has(next)) this.loadFrame(next).catch(() => {});
    return true;
  }

  async gotoFrame(index) {
    if (index < this.info.frame_start || index > this.info.frame_end || index === this.frame) return;
    await this.showFrame(index);
  }

  async nextFrame() {
    if (this.frame >= this.info.frame_end) {
      this.toast(this.unvisited().length ? "This is the last frame; some frames are not visited yet." : "Last frame. Submit when you are done (Ctrl+Enter).");
      return;
    }
    const from = this.frame, to = from + 1;
    if (this.writable()) {
      const here = this.store.live(from), there = this.store.live(to);
      const have = new Set(there.map((b) => b.track_id));
      const carry = here.filter((b) => !have.has(b.track_id));
      if (carry.length) await this.carry(from, carry, there.map((b) => b.box), new Map(), `carry ${carry.length} box(es) to frame ${to}`);
    }
    await this.showFrame(to);
  }

  async prevFrame() {
    if (this.frame <= this.info.frame_start) { this.toast("This is the first frame."); return; }
    await this.showFrame(this.frame - 1);
  }

  // T: carry the previous frame's boxes here again; locked boxes here stay and block.
  async retrack() {
    if (!this.writable()) return;
    if (this.frame <= this.info.frame_start) { this.toast("No previous frame to carry boxes from."); return; }
    const from = this.frame - 1;
    const here = this.store.live(this.frame), prev = this.store.live(from);
    const hereByTrack = new Map(here.map((b) => [b.track_id, b]));
    const prevTracks = new Set(prev.map((b) => b.track_id));
    const carry = prev.filter((b) => !(hereByTrack.get(b.track_id) || {}).locked);
    const obstacles = here.filter((b) => b.locked || !prevTracks.has(b.track_id)).map((b) => b.box);
    if (!carry.length) { this.toast("Nothing to carry: the previous frame has no unlocked boxes for this one."); return; }
    await this.carry(from, carry, obstacles, hereByTrack, `carry ${carry.length} box(es) again`);
  }

  async carry(from, boxes, obstacles, replace, label) {
    const method = this.features.has("tracking") ? this.settings.tracker : "copy";
    this.busy(`Carrying ${boxes.length} box(es) (${method})…`);
    let res;
    try {
      res = await this.api.post(`frames/${from}/track/`, {
        method, boxes: boxes.map((b) => ({ track_id: b.track_id, box: b.box })), obstacles,
      });
    } catch (err) {
      this.busy(null);
      this.toast(err instanceof NetworkError ? "Offline: boxes were not carried. Press T on the next frame to try again."
        : `Boxes were not carried: ${err.message}`, "error");
      return;
    }
    this.busy(null);
    const changes = [];
    for (const tb of res.boxes) {
      const src = boxes.find((b) => b.track_id === tb.track_id);
      const old = replace.get(tb.track_id);
      if (old) {
        const after = { ...stateOf(old), box: tb.box };
        if (sameState(old, after)) continue;
        changes.push({ uid: old.uid, before: stateOf(old), after });
        this.write(old.uid, after);
      } else {
        const state = { frame: res.to_frame, track_id: tb.track_id, class_name: src.class_name, source: "tracked",
                        locked: false, deleted: false, box: tb.box };
        const uid = newUid();
        this.write(uid, state);
        changes.push({ uid, before: null, after: state });
      }
    }
    if (changes.length) this.history.push(label, changes);
    this.refresh();
  }

  unvisited() {
    const out = [];
    for (let i = this.info.frame_start; i <= this.info.frame_end; i++) if (!this.visited.has(i)) out.push(i);
    return out;
  }

  // --- boxes ---------------------------------------------------------------------------------

  writable() {
    if (this.readOnly) { this.toast(this.readOnlyReason || "Read-only."); return false; }
    return true;
  }

  frameBoxes() {
    return this.store.live(this.frame).map((b) => (this.previews.has(b.uid) ? { ...b, box: this.previews.get(b.uid) } : b));
  }

  selected() {
    const b = this.selectedUid && this.store.get(this.selectedUid);
    if (!b || b.deleted || b.frame !== this.frame) return null;
    return this.previews.has(b.uid) ? { ...b, box: this.previews.get(b.uid) } : b;
  }

  // The only way a box changes: local store now, the sync queue saves it.
  write(uid, state) {
    const cur = this.store.get(uid);
    if (!cur) {
      const v = this.sync.enqueueCreate(uid, stateOf(state));
      this.store.put(uid, state, v);
    } else {
      if (sameState(cur, state)) return;
      const v = this.sync.enqueueUpdate(uid, cur.version, stateOf(state));
      this.store.put(uid, state, v);
    }
  }

  create(state, label) {
    if (!this.writable()) return null;
    const uid = newUid();
    this.write(uid, state);
    this.history.push(label, [{ uid, before: null, after: stateOf(state) }]);
    this.lastClass = state.class_name;
    this.select(uid);
    return uid;
  }

  edit(uid, changes, label, mergeKey = null) {
    if (!this.writable()) return;
    const cur = this.store.get(uid);
    if (!cur) return;
    if (cur.locked && !("locked" in changes && changes.locked === false)) {
      this.toast("This box is locked: press L to unlock it first.");
      return;
    }
    const before = stateOf(cur);
    const after = { ...before, ...changes };
    if (after.box) after.box = after.box.slice();
    after.box[6] = wrapYaw(after.box[6]);
    if (sameState(before, after)) return;
    this.write(uid, after);
    this.history.push(label, [{ uid, before, after }], mergeKey);
    this.refresh();
  }

  previewBox(uid, box) {
    if (box) this.previews.set(uid, box); else this.previews.delete(uid);
    this.refresh();
  }

  commitGeometry(uid, box, label) {
    this.previews.delete(uid);
    this.edit(uid, { box }, label);
    this.refresh(); // also when the edit was refused: the preview goes away
  }

  createDrawn(box) {
    if (!this.writable()) return;
    const range = this.current.index.heightRange(box);
    if (range && range[1] - range[0] > 0.3) { box[2] = (range[0] + range[1]) / 2; box[5] = Math.min(5, range[1] - range[0]); }
    this.create({ frame: this.frame, track_id: this.store.nextTrackId(), class_name: this.lastClass, source: "manual",
                  locked: false, deleted: false, box }, "draw a box");
  }

  groundGuess() { return this.current ? this.current.ground : -1.7; }

  pointNearBev(clientX, clientY) {
    const w = this.viewer.unproject("bev", clientX, clientY);
    const r = Math.max(0.3, 6 * this.viewer.metresPerPixel("bev"));
    const i = this.current.index.highestNear(w.x, w.y, r);
    if (i < 0) return null;
    const p = this.current.decoded.positions;
    return [p[3 * i], p[3 * i + 1], p[3 * i + 2]];
  }

  async oneClickAt(p) {
    if (!this.writable()) return;
    if (!this.features.has("oneclick")) { this.toast("One-click is not part of this task: draw boxes with B."); return; }
    const hit = this.frameBoxes().find((b) => contains(b.box, p[0], p[1], p[2], 0.05));
    if (hit) { this.select(hit.uid); this.toast(`Already boxed: ${hit.class_name} #${hit.track_id}.`); return; }
    const frame = this.frame, t0 = performance.now();
    this.busy("One-click…");
    let res;
    try {
      res = await this.api.post(`frames/${frame}/oneclick/`, { click: p });
    } catch (err) {
      this.busy(null);
      this.toast(err instanceof NetworkError ? "One-click needs the server (offline). Draw the box with B instead." : err.message, "error");
      return;
    }
    this.busy(null);
    this.metrics.oneclick_fetch_ms.push(performance.now() - t0);
    const timing = performance.getEntriesByType("resource").filter((e) => e.name.endsWith(`/frames/${frame}/oneclick/`)).pop();
    if (timing && timing.responseStart) this.metrics.oneclick_wait_ms.push(timing.responseStart - timing.requestStart);
    performance.clearResourceTimings();
    if (!res.ok) { this.toast(`One-click: ${res.reason}.`); return; }
    const cls = res.class_name && this.ontology.includes(res.class_name) ? res.class_name : this.lastClass;
    this.create({ frame, track_id: this.store.nextTrackId(), class_name: cls, source: "one_click", locked: false,
                  deleted: false, box: res.box }, "one-click");
    await this.viewer.nextRender();
    this.metrics.oneclick_ms.push(performance.now() - t0);
    this.metrics.oneclick_server_ms.push(res.ms);
  }

  async serverFit(kind) {
    const b = this.selected();
    if (!b || !this.writable()) { if (!b) this.toast("Select a box first."); return; }
    if (b.locked) { this.toast("This box is locked: press L to unlock it first."); return; }
    this.busy(kind === "refit" ? "Re-fitting…" : "Estimating the height…");
    try {
      const res = await this.api.post(`frames/${b.frame}/${kind === "refit" ? "refit" : "estimate-height"}/`, { box: b.box, class_name: b.class_name });
      this.edit(b.uid, { box: res.box }, kind === "refit" ? "re-fit" : "estimate height");
    } catch (err) {
      this.toast(err instanceof NetworkError ? "This needs the server (offline)." : err.message, "error");
    } finally { this.busy(null); }
  }

  select(uid) {
    this.selectedUid = uid;
    this.refresh();
  }

  // Redraw boxes, recolour the selected box's points, rebuild the sidebar.
  refresh() {
    if (!this.viewer || this.frame === undefined) return;
    const boxes = this.frameBoxes();
    this.viewer.setBoxes(boxes, this.selectedUid);
    const sel = this.selected();
    const inside = sel && this.current ? this.current.index.inBox(sel.box) : [];
    this.viewer.highlight(inside);
    this.renderObjects(boxes, sel, inside.length);
    this.renderProposals();
    $("hint-line").textContent = hintLine(this.mode, !!sel);
    $("btn-undo").disabled = !this.history.canUndo();
    $("btn-redo").disabled = !this.history.canRedo();
  }

  // --- undo / redo ---------------------------------------------------------------------------

  undo() {
    if (!this.writable()) return;
    const e = this.history.popUndo();
    if (!e) { this.toast("Nothing to undo."); return; }
    for (const c of [...e.changes].reverse()) this.write(c.uid, c.before || { ...c.after, deleted: true });
    this.afterHistory(e, "Undone");
  }

  redo() {
    if (!this.writable()) return;
    const e = this.history.popRedo();
    if (!e) { this.toast("Nothing to redo."); return; }
    for (const c of e.changes) this.write(c.uid, c.after);
    this.afterHistory(e, "Redone");
  }

  afterHistory(e, verb) {
    const uid = e.changes[0] && e.changes[0].uid;
    const b = uid && this.store.get(uid);
    if (b && !b.deleted && b.frame === this.frame) this.selectedUid = uid;
    else if (this.selectedUid && this.store.get(this.selectedUid)?.deleted) this.selectedUid = null;
    this.toast(`${verb}: ${e.label}`);
    this.sync.addEvent(verb === "Undone" ? "undo" : "redo", { frame: this.frame, data: { label: e.label } });
    this.refresh();
  }

  // --- autosave results ----------------------------------------------------------------------

  onSyncResult(r, op) {
    if (r.status === 200 || r.status === 201) {
      const cur = this.store.get(r.uid);
      if (cur && !this.sync.hasQueued(r.uid) && r.box) cur.version = r.box.version;
      return;
    }
    if (r.closed) {
      this.sync.clear();
      this.history.clear();
      this.setReadOnly(r.detail);
      return;
    }
    this.sync.dropUid(r.uid);
    if (r.current) this.store.put(r.uid, r.current, r.current.version);
    else if (op && op.op === "create") this.store.remove(r.uid);
    else this.api.get(`boxes/${r.uid}/`).then((b) => { this.store.put(b.uid, b, b.version); this.refresh(); })
      .catch(() => { this.store.remove(r.uid); this.refresh(); });
    this.toast(r.detail || "A change was refused by the server.", "error", 8000);
    this.refresh();
  }

  showSaveStatus(s) {
    const el = $("save-status");
    if (!el) return;
    if (this.readOnly) { el.textContent = "Read-only"; el.className = "save-status"; return; }
    if (s.pending && s.failures) {
      el.textContent = `${s.error === "offline" ? "Offline" : "Not saved yet"} · ${s.pending} change(s) kept here`;
      el.title = s.error || "";
      el.className = "save-status bad";
    } else if (s.pending || s.running) {
      el.textContent = `Saving ${s.pending || ""}…`;
      el.className = "save-status busy";
    } else {
      el.textContent = "All changes saved";
      el.className = "save-status ok";
    }
  }

  setReadOnly(reason) {
    this.readOnly = true;
    this.readOnlyReason = reason;
    const banner = $("banner");
    banner.textContent = reason;
    banner.hidden = false;
    this.showSaveStatus(this.sync.status());
    document.body.classList.add("read-only");
  }

  // A second tab of the same assignment takes over; this one pauses (one writer at a time).
  watchTabs() {
    if (!("BroadcastChannel" in window)) return;
    this.tabId = newUid();
    this.channel = new BroadcastChannel(`sane-assignment-${this.cfg.assignment}`);
    this.channel.onmessage = (ev) => {
      if (ev.data && ev.data.type === "hello" && ev.data.tab !== this.tabId && !this.readOnly) {
        this.sync.flush().finally(() => { this.sync.paused = true; });
        this.setReadOnly("This assignment is open in another tab; this tab is paused. Reload it to work here.");
      }
    };
    this.channel.postMessage({ type: "hello", tab: this.tabId });
  }

  activity() {
    const now = performance.now();
    if (now - this.lastActivity > 5000) {
      this.lastActivity = now;
      this.sync.addEvent("activity", { frame: this.frame });
    }
  }

  // --- proposals -----------------------------------------------------------------------------

  async loadProposals(index) {
    if (!this.features.has("proposals") || this.proposals.has(index)) { this.renderProposals(); return; }
    try {
      this.proposals.set(index, await this.api.get(`frames/${index}/proposals/`));
    } catch { return; }
    if (index === this.frame) this.renderProposals();
  }

  // Proposals worth a look: likely objects (a learned model scored them: walls and bushes score
  // low), with enough points, not under a box already, the nearest few first.
  visibleProposals() {
    if (!this.settings.show_proposals || !this.features.has("proposals")) return [];
    const list = this.proposals.get(this.frame) || [];
    const boxes = this.store.live(this.frame);
    const minScore = this.settings.show_unlikely_proposals ? 0 : (this.info.proposal_min_score ?? 0);
    return list.filter((p) => p.score >= minScore && p.point_count >= PROPOSAL_MIN_POINTS
      && !boxes.some((b) => footprintsOverlap(b.box, p.box)))
      .sort((a, b) => Math.hypot(a.box[0], a.box[1]) - Math.hypot(b.box[0], b.box[1]))
      .slice(0, PROPOSAL_MAX_SHOWN);
  }

  renderProposals() {
    const list = this.visibleProposals();
    if (this.hlProposal && !list.some((p) => p.id === this.hlProposal)) this.hlProposal = null;
    this.viewer.setProposals(list, this.hlProposal);
    $("proposal-panel").hidden = !this.features.has("proposals") || !this.settings.show_proposals;
    $("proposal-count").textContent = list.length ? `(${list.length})` : "(none on this frame)";
    $("btn-accept-all").disabled = !list.length;
  }

  highlightProposalAt(x, y) {
    const p = this.visibleProposals().find((q) => contains(q.box, x, y, q.box[2], 0.2));
    this.hlProposal = p ? p.id : null;
    if (p) { this.select(null); this.toast("Proposal: Enter accepts it."); }
    this.renderProposals();
    return !!p;
  }

  highlightProposalAt3D() { return false; }

  proposalState(p) {
    return { frame: this.frame, track_id: this.store.nextTrackId(), class_name: p.class_name && this.ontology.includes(p.class_name) ? p.class_name : this.lastClass,
             source: "proposal", locked: false, deleted: false, box: p.box.slice() };
  }

  acceptProposal() {
    const p = this.visibleProposals().find((q) => q.id === this.hlProposal);
    if (!p) { this.toast("Click a grey proposal first, then press Enter."); return; }
    this.hlProposal = null;
    this.create(this.proposalState(p), "accept a proposal");
  }

  acceptAllProposals() {
    if (!this.writable()) return;
    const list = this.visibleProposals();
    if (!list.length) { this.toast("No proposals to accept."); return; }
    const changes = [];
    for (const p of list) {
      const state = this.proposalState(p);
      const uid = newUid();
      this.write(uid, state);
      changes.push({ uid, before: null, after: stateOf(state) });
    }
    this.history.push(`accept ${changes.length} proposals`, changes);
    this.toast(`${changes.length} proposals accepted: check each one.`);
    this.refresh();
  }

  // --- keys ----------------------------------------------------------------------------------

  onKeyDown(e) {
    const tag = (e.target && e.target.tagName) || "";
    if (["INPUT", "SELECT", "TEXTAREA"].includes(tag)) {
      if (e.key === "Escape" || e.key === "Enter") e.target.blur();
      return;
    }
    this.activity();
    if (!$("help").hidden || !$("settings").hidden || !$("submit").hidden) {
      if (e.key === "Escape" || (e.key === "?" && !$("help").hidden)) { e.preventDefault(); this.closeOverlays(); }
      return;
    }
    if (e.key.toLowerCase() === "c" && !e.ctrlKey && !e.metaKey && !e.altKey) {
      e.preventDefault();
      if (e.repeat) return;
      if (this.mode !== "oneclick") { this.modeBeforeC = this.mode; this.setMode("oneclick"); this.cHeld = true; this.cHeldUsed = false; }
      else this.setMode("select");
      return;
    }
    const a = actionFor(e);
    if (!a) return;
    e.preventDefault();
    this.run(a[0], a[1]);
  }

  onKeyUp(e) {
    if (e.key.toLowerCase() === "c" && this.cHeld) {
      this.cHeld = false;
      if (this.cHeldUsed) this.setMode(this.modeBeforeC || "select"); // held C + click: back to the mode before
    }
  }

  run(action, arg) {
    const sel = this.selected();
    const need = () => { if (!sel) this.toast("Select a box first (click it, or Tab)."); return !!sel; };
    switch (action) {
      case "modeOneClick": this.setMode("oneclick"); break;
      case "modeDraw": this.setMode("draw"); break;
      case "modeSelect": this.setMode("select"); break;
      case "escape":
        if (this.mode !== "select") this.setMode("select");
        else if (this.hlProposal) { this.hlProposal = null; this.renderProposals(); }
        else this.select(null);
        break;
      case "selectNext": {
        const list = this.frameBoxes();
        if (!list.length) break;
        const i = list.findIndex((b) => b.uid === this.selectedUid);
        this.select(list[(i + arg + list.length) % list.length].uid);
        break;
      }
      case "focus": if (need()) this.viewer.focus(sel.box); break;
      case "move": if (need()) {
        const [x, y, z] = fromBox(sel.box, arg[0] * STEP, arg[1] * STEP, arg[2] * STEP);
        this.edit(sel.uid, { box: [x, y, z, ...sel.box.slice(3)] }, "move", `key:${sel.uid}`);
      } break;
      case "rotate": if (need()) {
        const b = sel.box.slice(); b[6] = wrapYaw(b[6] + arg * TURN);
        this.edit(sel.uid, { box: b }, "rotate", `key:${sel.uid}`);
      } break;
      case "resize": if (need()) {
        const b = sel.box.slice();
        b[3] = Math.max(0.1, b[3] + arg[0] * STEP); b[4] = Math.max(0.1, b[4] + arg[1] * STEP); b[5] = Math.max(0.1, b[5] + arg[2] * STEP);
        this.edit(sel.uid, { box: b }, "resize", `key:${sel.uid}`);
      } break;
      case "refit": this.serverFit("refit"); break;
      case "height": this.serverFit("height"); break;
      case "setClass": if (need()) {
        const name = this.ontology[arg];
        if (!name) break;
        this.lastClass = name;
        this.edit(sel.uid, { class_name: name }, `class ${name}`);
      } break;
      case "editTrack": if (need()) { $("sel-track").focus(); $("sel-track").select(); } break;
      case "lock": if (need()) this.edit(sel.uid, { locked: !sel.locked }, sel.locked ? "unlock" : "lock"); break;
      case "delete": if (need()) {
        if (sel.locked) { this.toast("This box is locked: press L to unlock it first."); break; }
        this.edit(sel.uid, { deleted: true }, `delete ${sel.class_name} #${sel.track_id}`);
        this.select(null);
      } break;
      case "nextFrame": this.nextFrame(); break;
      case "prevFrame": this.prevFrame(); break;
      case "retrack": this.retrack(); break;
      case "undo": this.undo(); break;
      case "redo": this.redo(); break;
      case "colorMode": this.changeSettings({ color_mode: this.settings.color_mode === "height" ? "intensity" : "height" }); break;
      case "pointSize": this.changeSettings({ point_size: Math.min(8, Math.max(0.5, this.settings.point_size + arg * 0.5)) }); break;
      case "toggleProposals": this.changeSettings({ show_proposals: !this.settings.show_proposals }); break;
      case "acceptProposal": this.acceptProposal(); break;
      case "acceptAllProposals": this.acceptAllProposals(); break;
      case "settings": this.openOverlay("settings"); break;
      case "help": this.openHelp(); break;
      case "submit": this.openSubmit(); break;
      default: break;
    }
  }

  setMode(mode) {
    if (mode === "oneclick" && !this.features.has("oneclick")) { this.toast("One-click is not part of this task: draw boxes with B."); return; }
    this.mode = mode;
    for (const b of document.querySelectorAll("[data-mode]")) b.classList.toggle("active", b.dataset.mode === mode);
    $("view-bev").style.cursor = mode === "draw" ? "crosshair" : mode === "oneclick" ? "cell" : "";
    $("view-main").style.cursor = mode === "oneclick" ? "cell" : "";
    $("hint-line").textContent = hintLine(mode, !!this.selected());
  }

  // --- settings ------------------------------------------------------------------------------

  applySettings() {
    const s = this.settings;
    this.viewer.setPointSize(s.point_size);
    this.viewer.setColorMode(s.color_mode);
    $("set-radius").value = s.oneclick_radius; $("out-radius").textContent = s.oneclick_radius.toFixed(2);
    $("set-tracker").value = s.tracker;
    $("set-size").value = s.point_size; $("out-size").textContent = s.point_size;
    $("set-color").value = s.color_mode;
    $("set-proposals").checked = s.show_proposals;
    $("set-unlikely").checked = !!s.show_unlikely_proposals;
    $("set-unlikely").disabled = !(this.info.proposal_min_score > 0); // nothing is hidden otherwise
    $("set-tracker").disabled = !this.features.has("tracking");
  }

  async changeSettings(changes) {
    Object.assign(this.settings, changes);
    this.applySettings();
    this.renderProposals();
    this.unsavedSettings = { ...(this.unsavedSettings || {}), ...changes };
    try {
      await this.api.patch("settings/", this.unsavedSettings);
      this.unsavedSettings = null;
    } catch (err) {
      if (err instanceof ApiError) { this.toast(err.message, "error"); this.unsavedSettings = null; }
      else setTimeout(() => { if (this.unsavedSettings) this.changeSettings({}); }, 10000);
    }
  }

  // --- submit --------------------------------------------------------------------------------

  openSubmit() {
    const missing = this.unvisited();
    const n = this.store.allLive().length;
    $("submit-summary").textContent = `${n} box(es) on ${this.info.frames.length} frame(s). Frames visited: ${this.info.frames.length - missing.length} of ${this.info.frames.length}.`;
    const problem = $("submit-problem");
    problem.hidden = !missing.length;
    problem.textContent = missing.length ? `Visit frame(s) ${missing.join(", ")} first (click them in the sidebar).` : "";
    $("submit-confirm").disabled = !!missing.length || this.readOnly;
    this.openOverlay("submit");
  }

  async confirmSubmit() {
    const problem = $("submit-problem");
    const say = (text) => { problem.textContent = text; problem.hidden = false; };
    $("submit-confirm").disabled = true;
    await this.sync.flush();
    if (this.sync.pending() || this.sync.events.length) {
      say(`${this.sync.pending()} change(s) are not saved yet (offline?). Submit again when the status says "All changes saved".`);
      $("submit-confirm").disabled = false;
      return;
    }
    let res;
    try {
      res = await this.api.post("submit/");
    } catch (err) {
      say(err instanceof NetworkError ? "Offline: try again when the network is back." : err.message);
      $("submit-confirm").disabled = err instanceof ApiError && err.status !== 409 ? false : !!(err instanceof ApiError);
      return;
    }
    this.closeOverlays();
    this.submitted = res;
    this.history.clear();
    this.setReadOnly("Submitted: thank you! The boxes are read-only now.");
    this.showDone(res);
  }

  // What the crowd side answered (workers.actions.submission): a completion code to show, a
  // marketplace to post to (MTurk's externalSubmit) or a page to continue to.
  showDone(res) {
    const crowd = res.crowd || {};
    $("done-detail").textContent = crowd.message || `${res.boxes} box(es) submitted.`;
    if (crowd.completion_code) {
      $("done-code").textContent = `Completion code: ${crowd.completion_code}`;
      $("done-code").hidden = false;
    }
    if (crowd.post_to) {
      const form = document.createElement("form");
      form.method = "POST";
      form.action = crowd.post_to;
      for (const [k, v] of Object.entries(crowd.fields || {})) {
        const input = document.createElement("input");
        input.type = "hidden"; input.name = k; input.value = v;
        form.appendChild(input);
      }
      document.body.appendChild(form);
      form.submit();
      return;
    }
    const next = crowd.redirect_url || crowd.next_url;
    if (next) { $("done-continue").href = next; $("done-continue").hidden = false; }
    this.openOverlay("done");
  }

  // --- the page around the views -------------------------------------------------------------

  busy(text) {
    const el = $("busy");
    el.hidden = !text;
    if (text) el.textContent = text;
  }

  toast(text, kind = "", ms = 3500) {
    const el = document.createElement("div");
    el.className = `toast ${kind}`;
    el.textContent = text;
    $("toasts").appendChild(el);
    while ($("toasts").children.length > 4) $("toasts").firstChild.remove();
    setTimeout(() => el.remove(), ms);
  }

  openOverlay(id) {
    this.closeOverlays();
    $(id).hidden = false;
  }

  closeOverlays() {
    for (const id of ["help", "settings", "submit", "done"]) $(id).hidden = true;
  }

  openHelp() {
    const groups = new Map();
    for (const h of HOTKEYS) {
      if (!groups.has(h.group)) groups.set(h.group, []);
      groups.get(h.group).push(h);
    }
    const keys = $("help-keys");
    keys.textContent = "";
    for (const [group, items] of groups) {
      const h3 = document.createElement("h3");
      h3.textContent = group;
      keys.appendChild(h3);
      for (const h of items) {
        const row = document.createElement("div");
        const k = document.createElement("span");
        k.className = "k";
        for (const key of h.keys) {
          const kbd = document.createElement("kbd");
          kbd.textContent = key;
          k.append(kbd, " ");
        }
        const t = document.createElement("span");
        t.textContent = h.text;
        row.append(k, t);
        keys.appendChild(row);
      }
    }
    this.openOverlay("help");
  }

  bindUi() {
    window.addEventListener("keydown", (e) => this.onKeyDown(e));
    window.addEventListener("keyup", (e) => this.onKeyUp(e));
    window.addEventListener("pagehide", () => this.sync.flushOnExit());
    document.addEventListener("visibilitychange", () => this.sync.addEvent(document.hidden ? "hidden" : "visible", { frame: this.frame }));
    window.addEventListener("blur", () => this.sync.addEvent("blur", { frame: this.frame }));
    window.addEventListener("focus", () => this.sync.addEvent("focus", { frame: this.frame }));
    let lastMove = 0;
    window.addEventListener("pointermove", () => { const t = performance.now(); if (t - lastMove > 1000) { lastMove = t; this.activity(); } });
    window.addEventListener("wheel", () => this.activity(), { passive: true });
    $("btn-prev").onclick = () => this.prevFrame();
    $("btn-next").onclick = () => this.nextFrame();
    for (const b of document.querySelectorAll("[data-mode]")) b.onclick = () => this.setMode(b.dataset.mode);
    $("btn-undo").onclick = () => this.undo();
    $("btn-redo").onclick = () => this.redo();
    $("btn-settings").onclick = () => this.openOverlay("settings");
    $("btn-help").onclick = () => this.openHelp();
    $("btn-submit").onclick = () => this.openSubmit();
    $("help-close").onclick = () => this.closeOverlays();
    $("settings-close").onclick = () => this.closeOverlays();
    $("submit-cancel").onclick = () => this.closeOverlays();
    $("submit-confirm").onclick = () => this.confirmSubmit();
    $("done-close").onclick = () => this.closeOverlays();
    $("btn-refit").onclick = () => this.run("refit");
    $("btn-height").onclick = () => this.run("height");
    $("btn-lock").onclick = () => this.run("lock");
    $("btn-delete").onclick = () => this.run("delete");
    $("btn-accept-all").onclick = () => this.acceptAllProposals();
    for (const id of ["help", "settings", "submit"]) $(id).addEventListener("click", (e) => { if (e.target.id === id) this.closeOverlays(); });
    $("set-radius").oninput = (e) => { $("out-radius").textContent = Number(e.target.value).toFixed(2); };
    $("set-radius").onchange = (e) => this.changeSettings({ oneclick_radius: Number(e.target.value) });
    $("set-tracker").onchange = (e) => this.changeSettings({ tracker: e.target.value });
    $("set-size").oninput = (e) => this.changeSettings({ point_size: Number(e.target.value) });
    $("set-color").onchange = (e) => this.changeSettings({ color_mode: e.target.value });
    $("set-proposals").onchange = (e) => this.changeSettings({ show_proposals: e.target.checked });
    $("set-unlikely").onchange = (e) => this.changeSettings({ show_unlikely_proposals: e.target.checked });
    $("sel-class").onchange = (e) => { const s = this.selected(); if (s) { this.lastClass = e.target.value; this.edit(s.uid, { class_name: e.target.value }, `class ${e.target.value}`); } e.target.blur(); };
    $("sel-track").onchange = (e) => {
      const s = this.selected();
      const v = Number(e.target.value);
      if (!s || !Number.isInteger(v) || v < 0) return;
      const other = this.store.byTrack(this.frame, v);
      if (other && other.uid !== s.uid) { this.toast(`Track ${v} already has a box on this frame.`, "error"); e.target.value = s.track_id; return; }
      this.edit(s.uid, { track_id: v }, `track id ${v}`);
    };
  }

  buildStaticUi() {
    const sel = $("sel-class");
    sel.textContent = "";
    this.ontology.forEach((name, i) => {
      const o = document.createElement("option");
      o.value = name;
      o.textContent = i < 9 ? `${i + 1} · ${name}` : name;
      sel.appendChild(o);
    });
    const chips = $("frame-chips");
    chips.textContent = "";
    for (const f of this.info.frames) {
      const li = document.createElement("li");
      li.textContent = String(f.index);
      li.dataset.index = f.index;
      li.title = `frame ${f.index} (${f.frame_id})`;
      li.onclick = () => this.gotoFrame(f.index);
      chips.appendChild(li);
    }
    this.setMode("select");
  }

  updateFrameUi() {
    const n = this.info.frames.length, pos = this.frame - this.info.frame_start + 1;
    $("frame-label").textContent = `Frame ${pos} / ${n}`;
    $("btn-prev").disabled = this.frame <= this.info.frame_start;
    $("btn-next").disabled = this.frame >= this.info.frame_end;
    for (const li of $("frame-chips").children) {
      const i = Number(li.dataset.index);
      li.classList.toggle("visited", this.visited.has(i));
      li.classList.toggle("current", i === this.frame);
    }
  }

  renderObjects(boxes, sel, insideCount) {
    const list = $("object-list");
    list.textContent = "";
    for (const b of boxes) {
      const li = document.createElement("li");
      li.classList.toggle("selected", !!sel && b.uid === sel.uid);
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = cssColor(b.class_name);
      const name = document.createElement("span");
      name.textContent = `${b.class_name} #${b.track_id}`;
      const meta = document.createElement("span");
      meta.className = "meta";
      meta.textContent = `${b.locked ? "locked · " : ""}${b.source.replace("_", "-")}`;
      li.append(sw, name, meta);
      li.onclick = () => this.select(b.uid);
      li.ondblclick = () => this.viewer.focus(b.box);
      list.appendChild(li);
    }
    $("object-count").textContent = boxes.length ? `(${boxes.length})` : "";
    $("object-empty").hidden = boxes.length > 0;
    const panel = $("selected-panel");
    panel.hidden = !sel;
    if (!sel) return;
    $("sel-class").value = sel.class_name;
    if (document.activeElement !== $("sel-track")) $("sel-track").value = sel.track_id;
    const b = sel.box;
    const dims = $("sel-dims");
    dims.textContent = "";
    const lines = [`x ${b[0].toFixed(2)}  y ${b[1].toFixed(2)}  z ${b[2].toFixed(2)} m`,
                   `l ${b[3].toFixed(2)}  w ${b[4].toFixed(2)}  h ${b[5].toFixed(2)} m`,
                   `heading ${(b[6] * 180 / Math.PI).toFixed(1)}°`];
    for (const t of lines) { const d = document.createElement("div"); d.textContent = t; dims.appendChild(d); }
    const pts = document.createElement("div");
    pts.className = "pts";
    pts.textContent = `${insideCount} points inside (pink)`;
    dims.appendChild(pts);
    $("btn-lock").textContent = sel.locked ? "Unlock " : "Lock ";
    $("btn-lock").appendChild(Object.assign(document.createElement("kbd"), { textContent: "L" }));
    for (const id of ["btn-refit", "btn-height", "btn-delete", "sel-class", "sel-track"]) $(id).disabled = sel.locked || this.readOnly;
  }
}
