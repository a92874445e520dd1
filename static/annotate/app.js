// The annotation tool: the boxes, the selection and the mode, and the one path every change of a
// box takes. Each idea around it lives in its own module and reaches the tool through `app`:
//   frames.js     frame loading, navigation and carrying boxes (tracking: →, ←, T, to the end)
//   tracks.js     whole-track edits: keyframe interpolation, one size per track
//   tools.js      one-click, drawing, re-fit and height estimation (the engine on the server)
//   proposals.js  the grey proposal boxes and accepting them
//   track_proposals.js  whole tracks pre-labelled (the auto tool): accept / reject one, re-fit around an edit
//   actions.js    what each action of the hotkey table (hotkeys.js) does, and the keys
//   sidebar.js    the object list and the selected box's panel
//   settings.js   the settings panel, kept per worker on the server
//   submit.js     submitting, and what the crowd side answers
//   session.js    save status, read-only, sync results, one tab at a time, activity events
//   ui.js         busy line, toasts, overlays, the help
//   camera_panel.js  the camera image under the views (frames with images), a click there one-clicks
//
// Every change of a box goes through write(): the local store shows it at once, the sync queue
// saves it (versioned, retried, kept across a tab close), and the history can undo it. Every user
// action that creates or changes a box also records one "action" event (action()): the reports'
// actions per object.
//
// The assignment's tool configuration (info.features, info.trackers) decides what the page offers:
// an element with data-feature="x" shows only where feature x is enabled, one with data-without="x"
// only where it is not.

import { ApiError, Api } from "../common/api.js";
import { wrapYaw } from "../common/geometry.js";
import { bindToolbar, Keys, runAction } from "./actions.js";
import { CameraDock } from "./camera_panel.js";
import { Frames, showPoseNote } from "./frames.js";
import { hintLine } from "./hotkeys.js";
import { Interactions } from "./interact.js";
import { Proposals } from "./proposals.js";
import { Session } from "./session.js";
import { SettingsPanel } from "./settings.js";
import { Sidebar } from "./sidebar.js";
import { BoxStore, History, newUid, sameState, stateOf } from "./store.js";
import { SubmitFlow } from "./submit.js";
import { SyncQueue } from "./sync.js";
import { BoxTools } from "./tools.js";
import { TrackProposals } from "./track_proposals.js";
import { TrackTools } from "./tracks.js";
import { $, bindOverlays, openHelp, toast } from "./ui.js";
import { Viewer } from "./viewer.js";

// Why a closed assignment opens read-only, in the worker's words (the API's status).
export function closedReason(status) {
  if (["submitted", "approved", "rejected"].includes(status)) {
    return `This assignment is submitted${status === "submitted" ? "" : ` and ${status}`}: its boxes can be looked at, not changed, and there is nothing left to submit.`;
  }
  return `This assignment is ${String(status).replace("_", " ")}: its boxes can be looked at, not changed.`;
}

export class App {
  constructor(cfg) {
    this.cfg = cfg;
    this.api = new Api(cfg);
    this.store = new BoxStore();
    this.history = new History(500, `sane:history:v1:${cfg.assignment}`); // kept across reloads
    this.mode = "select";
    this.selectedUid = null;
    this.joinTrack = null; // {track_id, class_name}: the object selected on another frame; a one-click here joins its track
    this.previews = new Map(); // uid -> box while dragging
    this.readOnly = false;
    this.lastClass = null;
    this.features = new Set(); // the configuration's features and trackers, once the assignment is loaded
    this.trackers = ["copy"];
    this.metrics = { payload_bytes: {}, first_render_ms: null, oneclick_ms: [], oneclick_fetch_ms: [], oneclick_wait_ms: [],
                     oneclick_server_ms: [] };
    this.frames = new Frames(this);
    this.tools = new BoxTools(this);
    this.tracks = new TrackTools(this);
    this.proposals = new Proposals(this);
    this.trackProposals = new TrackProposals(this);
    this.keys = new Keys(this);
    this.sidebar = new Sidebar(this);
    this.settingsPanel = new SettingsPanel(this);
    this.submitFlow = new SubmitFlow(this);
    this.session = new Session(this);
    this.camera = new CameraDock(this);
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
      onResult: (r, op) => this.session.onSyncResult(r, op),
      onStatus: (s) => this.session.showSaveStatus(s),
      onFatal: (msg) => this.session.setReadOnly(`Saving is refused: ${msg}`),
    });
    this.bindUi();
    this.info = await this.retrying(() => this.api.get(""));
    this.features = new Set(this.info.features);
    this.trackers = this.info.trackers || ["copy"];
    for (const el of document.querySelectorAll("[data-feature]")) el.hidden = !this.features.has(el.dataset.feature);
    for (const el of document.querySelectorAll("[data-without]")) el.hidden = this.features.has(el.dataset.without);
    showPoseNote(this.info, this.trackers);
    this.settings = { ...this.info.settings };
    this.ontology = this.info.ontology;
    this.lastClass = this.ontology.includes("Car") ? "Car" : this.ontology[0];
    for (const i of this.info.visited_frames) this.frames.visited.add(i);
    const boxes = await this.retrying(() => this.api.get("boxes/?deleted=1"));
    this.store.load(boxes);
    this.replayQueue();
    this.history.restore(this.store); // undo reaches back past a reload, unless the boxes changed elsewhere
    if (!this.info.writable) this.session.setReadOnly(closedReason(this.info.status));
    this.settingsPanel.apply();
    this.sidebar.build();
    this.frames.buildChips();
    this.setMode("select");
    this.session.watchTabs();
    const first = this.info.last_frame ?? this.info.frame_start;
    await this.frames.show(first, { prefetch: false }); // nothing else loads until the first frame is on screen
    await this.viewer.nextRender();
    this.metrics.first_render_ms = performance.now();
    this.camera.start(); // the camera image loads after the first render, never before
    this.trackProposals.load(); // so do the track proposals (the auto tool)
    this.frames.prefetchAround(first);
    if (!localStorage.getItem("sane:help-seen")) { openHelp(this.features); localStorage.setItem("sane:help-seen", "1"); }
    this.resolveReady(this.metrics);
    this.sync.flush();
  }

  bindUi() {
    this.keys.bind();
    this.session.bind();
    bindToolbar(this);
    bindOverlays();
    for (const b of document.querySelectorAll("[data-mode]")) b.onclick = () => this.setMode(b.dataset.mode);
    this.settingsPanel.bind();
    this.submitFlow.bind();
    this.sidebar.bind();
    this.camera.bind();
  }

  async retrying(fn) {
    for (let attempt = 0; ; attempt++) {
      try { return await fn(); } catch (err) {
        if (err instanceof ApiError) { this.fatal(err.message); throw err; }
        this.session.showSaveStatus({ pending: this.sync.pending(), error: "offline", failures: 1 });
        await new Promise((r) => setTimeout(r, Math.min(10000, 1000 * 2 ** attempt)));
      }
    }
  }

  fatal(message) {
    $("save-status").textContent = message;
    $("save-status").className = "save-status bad";
    toast(message, "error", 15000);
  }

  // Writes queued by an earlier page (closed tab, lost network) are shown on top of the server's
  // boxes and sent again; the server answers a write it already stored from what it stored.
  replayQueue() {
    for (const op of this.sync.ops) {
      const server = this.store.get(op.uid);
      this.store.put(op.uid, { ...(server ? stateOf(server) : {}), ...op.state }, op.result);
    }
    if (this.sync.ops.length) toast(`${this.sync.ops.length} unsaved change(s) from your last visit restored; saving them now.`);
  }

  // An action of the hotkey table (actions.js), from a key, a button or a test.
  run(action, arg) { runAction(this, action, arg); }

  // One user action that created or changed a box: what ("key", "drag", "click", "draw", "accept",
  // "carry", "class", "accept_track", "reject_track": tasks/effort.py ACTION_WHATS), the box's uid (null for several) and details. Each key press counts, also
  // when the sync queue saves several as one write.
  action(what, uid, data = {}) {
    this.sync.addEvent("action", { frame: this.frame, box: uid || null, data: { what, ...data } });
  }

  // --- boxes ---------------------------------------------------------------------------------

  writable() {
    if (this.readOnly) { toast(this.readOnlyReason || "Read-only."); return false; }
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

  // Several new or changed boxes as one undo step ([{uid, before, after}] with before null for a new box);
  // marks: the track proposals' decisions the step makes ([{key, before, after}], track_proposals.js).
  writeAll(label, changes, marks = null) {
    for (const c of changes) this.write(c.uid, c.after);
    if (changes.length || (marks && marks.length)) this.history.push(label, changes, null, 900, marks);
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
    if (!this.writable()) return false;
    const cur = this.store.get(uid);
    if (!cur) return false;
    if (cur.locked && !("locked" in changes && changes.locked === false)) {
      toast("This box is locked: press L to unlock it first.");
      return false;
    }
    const before = stateOf(cur);
    const after = { ...before, ...changes };
    if (!("interpolated" in changes)) after.interpolated = false; // the worker touched it: no longer interpolated
    if (after.box) after.box = after.box.slice();
    after.box[6] = wrapYaw(after.box[6]);
    if (sameState(before, after)) return false;
    const around = this.trackProposals.refit(cur, after); // a box of an accepted track: the frames around it follow
    this.write(uid, after);
    for (const c of around) this.write(c.uid, c.after);
    this.history.push(label, [{ uid, before, after }, ...around], mergeKey);
    this.refresh();
    return true; // changed (the caller records the user's action)
  }

  previewBox(uid, box) {
    if (box) this.previews.set(uid, box); else this.previews.delete(uid);
    this.refresh();
  }

  commitGeometry(uid, box, label) {
    this.previews.delete(uid);
    const changed = this.edit(uid, { box }, label);
    this.refresh(); // also when the edit was refused: the preview goes away
    return changed;
  }

  select(uid) {
    this.selectedUid = uid;
    if (uid) this.joinTrack = null;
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
    this.sidebar.render(boxes, sel, inside.length);
    this.proposals.render();
    this.trackProposals.render();
    this.camera.render(boxes, sel);
    this.showHints(!!sel);
    $("btn-undo").disabled = this.readOnly || !this.history.canUndo();
    $("btn-redo").disabled = this.readOnly || !this.history.canRedo();
  }

  setMode(mode) {
    if (mode !== "select" && this.readOnly) { toast(this.readOnlyReason || "Read-only."); return; }
    if (mode === "oneclick" && !this.features.has("oneclick")) { toast("One-click is not part of this task: draw boxes with B."); return; }
    this.mode = mode;
    for (const b of document.querySelectorAll("[data-mode]")) b.classList.toggle("active", b.dataset.mode === mode);
    $("view-bev").style.cursor = mode === "draw" ? "crosshair" : mode === "oneclick" ? "cell" : "";
    $("view-main").style.cursor = mode === "oneclick" ? "cell" : "";
    this.showHints(!!this.selected());
  }

  showHints(hasSelection) {
    const proposals = { shown: this.proposals.visible().length, highlighted: !!this.proposals.current() };
    const tracks = { open: this.trackProposals.loaded ? this.trackProposals.undecided().length : 0,
                     highlighted: !!this.trackProposals.current() };
    const text = hintLine(this.mode, hasSelection, this.features, this.joinLabel(), proposals, this.readOnly, tracks);
    $("hint-line").textContent = text;
    $("hint-line").title = text;
  }

  joinLabel() { return this.joinTrack ? `${this.joinTrack.class_name} #${this.joinTrack.track_id}` : null; }

  // --- undo / redo ---------------------------------------------------------------------------

  undo() {
    if (!this.writable()) return;
    const e = this.history.popUndo();
    if (!e) { toast("Nothing to undo."); return; }
    for (const c of [...e.changes].reverse()) this.write(c.uid, c.before || { ...c.after, deleted: true });
    this.trackProposals.applyMarks(e.marks, "before");
    if (e.changes.length) this.action("key", e.changes.length === 1 ? e.changes[0].uid : null, { op: "undo", boxes: e.changes.length });
    this.afterHistory(e, "Undone");
  }

  redo() {
    if (!this.writable()) return;
    const e = this.history.popRedo();
    if (!e) { toast("Nothing to redo."); return; }
    for (const c of e.changes) this.write(c.uid, c.after);
    this.trackProposals.applyMarks(e.marks, "after");
    if (e.changes.length) this.action("key", e.changes.length === 1 ? e.changes[0].uid : null, { op: "redo", boxes: e.changes.length });
    this.afterHistory(e, "Redone");
  }

  afterHistory(e, verb) {
    const uid = e.changes[0] && e.changes[0].uid;
    const b = uid && this.store.get(uid);
    if (b && !b.deleted && b.frame === this.frame) this.selectedUid = uid;
    else if (this.selectedUid && this.store.get(this.selectedUid)?.deleted) this.selectedUid = null;
    toast(`${verb}: ${e.label}`);
    this.sync.addEvent(verb === "Undone" ? "undo" : "redo", { frame: this.frame, data: { label: e.label } });
    this.refresh();
  }
}
