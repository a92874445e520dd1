// Proposals: the grey boxes the precompute found on a frame (scored by a learned model: walls and
// bushes score low). J / Shift+J (or a click) highlights one, Enter accepts it, Shift+P accepts all shown.

import { contains, footprintsOverlap } from "../common/geometry.js";
import { newUid } from "./store.js";
import { $, toast } from "./ui.js";

const PROPOSAL_MIN_POINTS = 40; // sane/bench/proposals.py SHOWN_MIN_POINTS follows this rule
const PROPOSAL_MAX_SHOWN = 30;
// Client-side guards on what the page itself sees: a proposal over the ego car's own footprint (the
// LiDAR's origin, KITTI's ~4.8 × 1.8 m car with a margin), or one with fewer than OBJECT_MIN_POINTS
// points of the loaded frame above its bottom 0.3 m (nothing but ground under it: the empty ring of
// no returns around the ego car), is no object and is not shown.
export const EGO_FOOTPRINT = [0, 0, 0, 5.2, 2.3, 2, 0];
const OBJECT_MIN_POINTS = 10;
const ABOVE_GROUND = 0.3;

export class Proposals {
  constructor(app) {
    this.app = app;
    this.byFrame = new Map(); // frame index -> list
    this.highlighted = null; // id of the highlighted proposal
    this.support = new Map(); // proposal id -> its points above the ground on the loaded frame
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
    if (!app.settings.show_proposals || !app.features.has("proposals") || app.readOnly) return []; // read-only: nothing to accept
    const list = this.byFrame.get(app.frame) || [];
    const boxes = app.store.live(app.frame);
    const minScore = app.settings.show_unlikely_proposals ? 0 : (app.info.proposal_min_score ?? 0);
    const tracks = app.trackProposals.visible(); // a track proposal shown over one shows it already
    return list.filter((p) => p.score >= minScore && p.point_count >= PROPOSAL_MIN_POINTS
      && !footprintsOverlap(EGO_FOOTPRINT, p.box) && this.objectPoints(p) >= OBJECT_MIN_POINTS
      && !boxes.some((b) => footprintsOverlap(b.box, p.box)) && !tracks.some((t) => footprintsOverlap(t.box, p.box)))
      .sort((a, b) => Math.hypot(a.box[0], a.box[1]) - Math.hypot(b.box[0], b.box[1]))
      .slice(0, PROPOSAL_MAX_SHOWN);
  }

  // The points of the loaded frame inside the proposal above its bottom 0.3 m (cached per proposal).
  objectPoints(p) {
    const cur = this.app.current;
    if (!cur || this.app.frame === undefined) return 0;
    if (!this.support.has(p.id)) {
      const pos = cur.index.positions, bottom = p.box[2] - p.box[5] / 2 + ABOVE_GROUND;
      this.support.set(p.id, cur.index.inBox(p.box).filter((i) => pos[3 * i + 2] > bottom).length);
    }
    return this.support.get(p.id);
  }

  // The highlighted proposal, or null.
  current() {
    return this.highlighted ? this.visible().find((p) => p.id === this.highlighted) || null : null;
  }

  // J / Shift+J: highlight the next / previous proposal shown (nearest first); Enter accepts it.
  cycle(step) {
    const app = this.app;
    const list = this.visible();
    if (!list.length) { toast(app.settings.show_proposals ? "No proposals on this frame." : "Proposals are hidden: P shows them."); return; }
    const i = list.findIndex((p) => p.id === this.highlighted);
    const k = i < 0 ? (step > 0 ? 0 : list.length - 1) : (i + step + list.length) % list.length;
    const p = list[k];
    this.highlighted = p.id;
    app.select(null); // refreshes: the hint line and the views show the highlight
    app.viewer.reveal(p.box);
    const what = [p.class_name, p.source ? `from ${p.source}` : ""].filter(Boolean).join(", "); // source: the model that proposed it
    toast(`Proposal ${k + 1} of ${list.length}${what ? ` (${what})` : ""}: Enter accepts it, J goes to the next.`);
  }

  render() {
    const app = this.app;
    const list = this.visible();
    if (this.highlighted && !list.some((p) => p.id === this.highlighted)) this.highlighted = null;
    app.viewer.setProposals(list, this.highlighted);
    $("proposal-panel").hidden = !app.features.has("proposals") || !app.settings.show_proposals || app.readOnly;
    $("proposal-count").textContent = list.length ? `(${list.length})` : "(none on this frame)";
    $("btn-accept-all").disabled = !list.length;
    $("btn-next-proposal").disabled = !list.length;
    if (app.viewer && app.frame !== undefined) app.showHints(!!app.selected());
  }

  // A click in the bird's-eye view at (x, y): highlights the proposal there; false when none is.
  highlightAt(x, y) {
    const p = this.visible().find((q) => contains(q.box, x, y, q.box[2], 0.2));
    this.highlighted = p ? p.id : null;
    if (p) { this.app.select(null); toast("Proposal: Enter accepts it (J goes through them one by one)."); }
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
    if (!p) { toast("Highlight a proposal first (J, or click a grey box), then press Enter."); return; }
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
