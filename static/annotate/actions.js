// What each action of the hotkey table does: one handler per action name. The table in hotkeys.js
// stays the single list of actions and keys (it drives the key handler and the help overlay);
// this module fails to load when an action there has no handler here, or a handler no keys.
// An action whose feature the assignment's tool configuration lacks does nothing but say so.
// Every key press that changes a box records one "action" event (app.action), even when the sync
// queue saves several presses as one write.

import { fromBox, wrapYaw } from "../common/geometry.js";
import { actionFor, featureOf, HOTKEYS } from "./hotkeys.js";
import { $, closeOverlays, dialogKey, keyOverlayOpen, openHelp, openOverlay, openOverlayId, toast } from "./ui.js";

const STEP = 0.05; // metres per key press
const TURN = Math.PI / 180; // one degree

// A handler that needs the selected box gets it: handler(app, box, arg).
const onSelected = (handler) => (app, arg) => {
  const sel = app.selected();
  if (!sel) { toast("Select a box first (click it, or Tab)."); return; }
  handler(app, sel, arg);
};

// action name -> handler(app, arg); arg is the hotkey's argument (hotkeys.js actionFor).
export const ACTIONS = {
  // Create
  modeOneClick: (app) => app.setMode("oneclick"),
  modeDraw: (app) => app.setMode("draw"),
  modeSelect: (app) => app.setMode("select"),
  nextProposal: (app, step) => app.proposals.cycle(step),
  acceptProposal: (app) => app.proposals.accept(),
  acceptAllProposals: (app) => app.proposals.acceptAll(),
  // Tracks
  nextTrack: (app) => app.trackProposals.next(),
  acceptTrack: (app) => app.trackProposals.accept(),
  rejectTrack: (app) => app.trackProposals.reject(),
  // Select
  selectNext: (app, step) => {
    const list = app.frameBoxes();
    if (!list.length) return;
    const i = list.findIndex((b) => b.uid === app.selectedUid);
    app.select(list[(i + step + list.length) % list.length].uid);
  },
  escape: (app) => {
    if (app.mode !== "select") app.setMode("select");
    else if (app.trackProposals.current()) app.trackProposals.clearHighlight();
    else if (app.proposals.highlighted) app.proposals.clearHighlight();
    else if (app.joinTrack) { app.joinTrack = null; app.refresh(); toast("A one-click makes a new track again."); }
    else app.select(null);
  },
  focus: (app) => {
    const target = app.selected() || app.proposals.current() || app.trackProposals.visible().find((t) => t.key === app.trackProposals.highlighted);
    if (target) app.viewer.focus(target.box); else toast("Select a box first (click it, or Tab), or highlight a proposal (J).");
  },
  // Edit
  move: onSelected((app, sel, [dx, dy, dz]) => {
    const [x, y, z] = fromBox(sel.box, dx * STEP, dy * STEP, dz * STEP);
    if (app.edit(sel.uid, { box: [x, y, z, ...sel.box.slice(3)] }, "move", `key:${sel.uid}`)) app.action("key", sel.uid, { op: "move" });
  }),
  rotate: onSelected((app, sel, turns) => {
    const b = sel.box.slice();
    b[6] = wrapYaw(b[6] + turns * TURN);
    if (app.edit(sel.uid, { box: b }, "rotate", `key:${sel.uid}`)) app.action("key", sel.uid, { op: "rotate" });
  }),
  resize: onSelected((app, sel, grow) => {
    const b = sel.box.slice();
    for (let k = 0; k < 3; k++) b[3 + k] = Math.max(0.1, b[3 + k] + grow[k] * STEP);
    if (app.edit(sel.uid, { box: b }, "resize", `key:${sel.uid}`)) app.action("key", sel.uid, { op: "resize" });
  }),
  refit: (app) => app.tools.serverFit("refit"),
  height: (app) => app.tools.serverFit("height"),
  setClass: onSelected((app, sel, k) => {
    const name = app.ontology[k];
    if (!name) return;
    app.lastClass = name;
    if (app.edit(sel.uid, { class_name: name }, `class ${name}`)) app.action("class", sel.uid, { class_name: name });
  }),
  editTrack: onSelected(() => { $("sel-track").focus(); $("sel-track").select(); }),
  lock: onSelected((app, sel) => {
    if (app.edit(sel.uid, { locked: !sel.locked }, sel.locked ? "unlock" : "lock")) app.action("key", sel.uid, { op: "lock" });
  }),
  delete: onSelected((app, sel) => {
    if (sel.locked) { toast("This box is locked: press L to unlock it first."); return; }
    if (app.edit(sel.uid, { deleted: true }, `delete ${sel.class_name} #${sel.track_id}`)) app.action("key", sel.uid, { op: "delete" });
    app.select(null);
  }),
  // Frames
  nextFrame: (app) => app.frames.next(),
  prevFrame: (app) => app.frames.prev(),
  carryToEnd: (app) => app.frames.carryToEnd(1),
  carryToStart: (app) => app.frames.carryToEnd(-1),
  retrack: (app) => app.frames.retrack(),
  // Track
  sizeToTrack: (app) => app.tracks.sizeToTrack(),
  bestSize: (app) => app.tracks.bestSize(),
  interpolate: (app) => app.tracks.interpolate(),
  confirmInterpolated: (app) => app.tracks.confirm(),
  // History
  undo: (app) => app.undo(),
  redo: (app) => app.redo(),
  // View
  colorMode: (app) => app.settingsPanel.change({ color_mode: app.settings.color_mode === "height" ? "intensity" : "height" }),
  pointSize: (app, step) => app.settingsPanel.change({ point_size: Math.min(8, Math.max(0.5, app.settings.point_size + step * 0.5)) }),
  cameraPoints: (app) => app.camera.togglePoints(),
  cameraPanel: (app) => app.camera.toggleHidden(),
  toggleProposals: (app) => app.settingsPanel.change({ show_proposals: !app.settings.show_proposals }),
  settings: () => openOverlay("settings"),
  help: (app) => openHelp(app.features),
  // Finish
  submit: (app) => app.submitFlow.open(),
};

const tabled = new Set(HOTKEYS.map((h) => h.action));
const missing = [...tabled].filter((a) => !(a in ACTIONS)), unkeyed = Object.keys(ACTIONS).filter((a) => !tabled.has(a));
if (missing.length || unkeyed.length) throw new Error(`hotkeys.js and actions.js disagree: no handler for [${missing}], no keys for [${unkeyed}]`);

const FEATURE_TEXT = { oneclick: "One-click (and re-fit, height)", proposals: "Proposals", motion: "Interpolation (the motion model)",
                       guided: "The track's size from its best-seen frames (guided tracking)",
                       tracks: "Track proposals (whole tracks pre-labelled)" };

export function runAction(app, action, arg) {
  const handler = ACTIONS[action];
  if (!handler) return;
  const feature = featureOf(action);
  if (feature && !app.features.has(feature)) { toast(`${FEATURE_TEXT[feature] || feature}: not part of this task.`); return; }
  handler(app, arg);
}

// Toolbar and sidebar buttons that run an action of the table.
const BUTTONS = {
  "btn-prev": "prevFrame", "btn-next": "nextFrame", "btn-undo": "undo", "btn-redo": "redo", "btn-settings": "settings",
  "btn-help": "help", "btn-submit": "submit", "btn-refit": "refit", "btn-height": "height", "btn-lock": "lock",
  "btn-delete": "delete", "btn-accept-all": "acceptAllProposals", "btn-next-proposal": "nextProposal", "btn-carry-start": "carryToStart", "btn-carry-end": "carryToEnd",
  "btn-size-track": "sizeToTrack", "btn-best-size": "bestSize", "btn-interpolate": "interpolate", "btn-confirm": "confirmInterpolated",
  "btn-next-track": "nextTrack", "btn-accept-track": "acceptTrack", "btn-reject-track": "rejectTrack",
};

export function bindToolbar(app) {
  for (const [id, action] of Object.entries(BUTTONS)) $(id).onclick = () => app.run(action);
}

// The keyboard: hotkeys.js maps a key to an action; C is special (press: one-click mode, or hold it and click).
export class Keys {
  constructor(app) {
    this.app = app;
    this.cHeld = false; // C is down: a click one-clicks
    this.cHeldUsed = false; // ... and it did: on release, back to the mode before
    this.modeBeforeC = null;
  }

  bind() {
    window.addEventListener("keydown", (e) => this.down(e));
    window.addEventListener("keyup", (e) => this.up(e));
  }

  down(e) {
    const app = this.app;
    if (keyOverlayOpen()) { // a dialog has the keys: none reaches the tool behind it
      app.session.activity();
      if (e.key === "?" && openOverlayId() === "help") { e.preventDefault(); closeOverlays(); return; }
      dialogKey(e);
      return;
    }
    const tag = (e.target && e.target.tagName) || "";
    if (["INPUT", "SELECT", "TEXTAREA"].includes(tag)) {
      if (e.key === "Escape" || e.key === "Enter") e.target.blur();
      return;
    }
    app.session.activity();
    if (e.key.toLowerCase() === "c" && !e.ctrlKey && !e.metaKey && !e.altKey) {
      e.preventDefault();
      if (e.repeat) return;
      if (!app.features.has("oneclick")) { app.run("modeOneClick"); return; } // says it is not part of this task
      if (app.mode !== "oneclick") { this.modeBeforeC = app.mode; app.setMode("oneclick"); this.cHeld = true; this.cHeldUsed = false; }
      else app.setMode("select");
      return;
    }
    const a = actionFor(e);
    if (!a) return;
    e.preventDefault();
    app.run(a[0], a[1]);
  }

  up(e) {
    if (e.key.toLowerCase() === "c" && this.cHeld) {
      this.cHeld = false;
      if (this.cHeldUsed) this.app.setMode(this.modeBeforeC || "select"); // held C + click: back to the mode before
    }
  }
}
