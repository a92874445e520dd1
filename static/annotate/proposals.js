// Proposals: the grey boxes the precompute found on a frame (scored by a learned model: walls and
// bushes score low). A click highlights one, Enter accepts it, Shift+P accepts all shown.

import { contains, footprintsOverlap } from "../common/geometry.js";
import { newUid } from "./store.js";
import { $, toast } from "./ui.js";

const PROPOSAL_MIN_POINTS = 40; // sane/bench/proposals.py SHOWN_MIN_POINTS follows this rule
const PROPOSAL_MAX_SHOWN = 30;

export class Proposals {
  constructor(app) {
    this.app = app;
    this.byFrame = new Map(); // frame index -> list
    this.highlighted = null; // id of the highlighted proposal
  }

  async load(index) {
    const app = this.app;
    if (!app.features.has("proposals") || this.byFrame.has(index)) { this.render(); return; }
    try {
      this.byFrame.set(index, await app.api.get(`frames/${index}/proposals/`));
    } catch { return; }
    if (index === app.frame) this.render();
  }

  // Proposals worth a look: likely objects, with enough points, not under a box already, the
  // nearest few first.
  visible() {
    const app = this.app;
    if (!app.settings.show_proposals || !app.features.has("proposals")) return [];
    const list = this.byFrame.get(app.frame) || [];
    const boxes = app.store.live(app.frame);
    const minScore = app.settings.show_unlikely_proposals ? 0 : (app.info.proposal_min_score ?? 0);
    return list.filter((p) => p.score >= minScore && p.point_count >= PROPOSAL_MIN_POINTS
      && !boxes.some((b) => footprintsOverlap(b.box, p.box)))
      .sort((a, b) => Math.hypot(a.box[0], a.box[1]) - Math.hypot(b.box[0], b.box[1]))
      .slice(0, PROPOSAL_MAX_SHOWN);
  }

  render() {
    const app = this.app;
    const list = this.visible();
    if (this.highlighted && !list.some((p) => p.id === this.highlighted)) this.highlighted = null;
    app.viewer.setProposals(list, this.highlighted);
    $("proposal-panel").hidden = !app.features.has("proposals") || !app.settings.show_proposals;
    $("proposal-count").textContent = list.length ? `(${list.length})` : "(none on this frame)";
    $("btn-accept-all").disabled = !list.length;
  }

  // A click in the bird's-eye view at (x, y): highlights the proposal there; false when none is.
  highlightAt(x, y) {
    const p = this.visible().find((q) => contains(q.box, x, y, q.box[2], 0.2));
    this.highlighted = p ? p.id : null;
    if (p) { this.app.select(null); toast("Proposal: Enter accepts it."); }
    this.render();
    return !!p;
  }

  clearHighlight() {
    this.highlighted = null;
    this.render();
  }

  boxState(p, trackId) {
    const app = this.app;
    return { frame: app.frame, track_id: trackId, class_name: p.class_name && app.ontology.includes(p.class_name) ? p.class_name : app.lastClass,
             source: "proposal", locked: false, deleted: false, box: p.box.slice() };
  }

  accept() {
    const app = this.app;
    const p = this.visible().find((q) => q.id === this.highlighted);
    if (!p) { toast("Click a grey proposal first, then press Enter."); return; }
    this.highlighted = null;
    const uid = app.create(this.boxState(p, app.store.nextTrackId()), "accept a proposal");
    if (uid) app.action("accept", uid, { proposal: p.id });
  }

  acceptAll() {
    const app = this.app;
    if (!app.writable()) return;
    const list = this.visible();
    if (!list.length) { toast("No proposals to accept."); return; }
    let track = app.store.nextTrackId();
    const changes = list.map((p) => ({ uid: newUid(), before: null, after: this.boxState(p, track++) }));
    app.writeAll(`accept ${list.length} proposals`, changes);
    app.action("accept", changes.length === 1 ? changes[0].uid : null, { boxes: changes.length });
    toast(`${list.length} proposals accepted: check each one.`);
    app.refresh();
  }
}
