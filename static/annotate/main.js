// Entry point of the annotation page: reads the page's config, starts the tool, exposes a small
// hook (window.saneTool) that tests and embedding pages use to wait for it and read its state.

import { App } from "./app.js";

const cfg = JSON.parse(document.getElementById("sane-config").textContent);
const app = new App(cfg);

window.saneTool = {
  app,
  ready: app.ready,
  metrics: app.metrics,
  project: (view, x, y, z) => app.viewer.project(view, x, y, z),
  flush: () => app.sync.flush(),
  camera: () => app.camera.debug(),
  imageToClient: (u, v) => app.camera.panel.toClient(u, v),
  state: () => ({
    frame: app.frame,
    mode: app.mode,
    selected: app.selectedUid,
    readOnly: app.readOnly,
    pending: app.sync.pending(),
    pendingEvents: app.sync.events.length,
    syncFailures: app.sync.failures,
    canUndo: app.history.canUndo(),
    canRedo: app.history.canRedo(),
    proposals: app.proposals.visible().map((p) => ({ id: p.id, box: p.box, score: p.score })),
    proposalMinScore: app.info ? app.info.proposal_min_score : null,
    features: app.features ? [...app.features] : [],
    trackers: app.trackers || [],
    highlightedProposal: app.proposals.highlighted || null,
    trackProposals: app.trackProposals.debug(),
    unsavedSettings: app.settingsPanel.unsaved,
    joinTrack: app.joinTrack,
    history_top: app.history.done.length ? app.history.done[app.history.done.length - 1].label : "",
    carryReport: app.frames.lastReport || null,
    motionFrame: app.info ? app.info.motion_frame : null,
    boxes: app.store.allLive().map((b) => ({ uid: b.uid, frame: b.frame, track_id: b.track_id, class_name: b.class_name,
                                               source: b.source, locked: b.locked, interpolated: !!b.interpolated,
                                               version: b.version, box: b.box })),
  }),
};

app.start().catch((err) => {
  console.error(err);
  const el = document.getElementById("save-status");
  if (el) { el.textContent = `The tool could not start: ${err.message}`; el.className = "save-status bad"; }
});
