// Track proposals (the auto tool, feature "tracks"): whole tracks pre-labelled offboard before the
// worker starts. They are fetched once (track-proposals/, doubtful first) and drawn on the frame in a
// colour from their confidence (orange: doubtful, green: confident) with a label; the sidebar lists
// every track of the task. Shift+N goes to the next undecided track (doubtful first: to a frame where
// it is, highlighted), Shift+Enter accepts the highlighted track (its boxes on all its frames, source
// "track", one new track id, one undo step), Shift+X rejects it (hidden, one undo step).
//
// A decision is an undo step like a box edit (the history's `marks`) and is recorded as an event
// (track_accept / track_reject, and track_reopen when undone), so the server answers it on reload.
//
// Accepted boxes are filled boxes (interpolated: dashed, listed) until the worker touches them: an
// edit of one makes its frame a keyframe (tracks.js's notion) and re-fits the frames around it: the
// change (centre in the box's own frame, size, yaw) spreads over the track's interpolated boxes,
// decaying linearly to zero at the nearest other keyframe (held in full where none is on that side), in the
// same undo step as the edit.

import { contains, footprintsOverlap, wrapYaw } from "../common/geometry.js";
import { newUid, stateOf } from "./store.js";
import { $, toast } from "./ui.js";

const TRACK_EVENTS = ["track_accept", "track_reject", "track_reopen"];
export const DOUBTFUL_BELOW = 0.7; // the list marks tracks below this confidence as doubtful (the server sends those >= the shown score, 0.5)

// Orange (doubtful) to green (confident), as 0xRRGGBB.
export function confidenceColor(c) {
  const t = Math.min(1, Math.max(0, Number(c) || 0));
  const lo = [255, 140, 40], hi = [70, 220, 120];
  const [r, g, b] = lo.map((v, i) => Math.round(v + t * (hi[i] - v)));
  return (r << 16) | (g << 8) | b;
}

// The box `box` changed by `w` times the change from `before` to `after` (centre in the box's own
// frame: along its heading, to its left, up; size; yaw).
export function spreadChange(box, before, after, w) {
  const c = Math.cos(before[6]), s = Math.sin(before[6]);
  const dx = after[0] - before[0], dy = after[1] - before[1];
  const along = c * dx + s * dy, left = -s * dx + c * dy;
  const cn = Math.cos(box[6]), sn = Math.sin(box[6]);
  const out = box.slice();
  out[0] += w * (cn * along - sn * left);
  out[1] += w * (sn * along + cn * left);
  out[2] += w * (after[2] - before[2]);
  for (let k = 3; k < 6; k++) out[k] = Math.max(0.1, box[k] + w * (after[k] - before[k]));
  out[6] = wrapYaw(box[6] + w * wrapYaw(after[6] - before[6]));
  return out;
}

export class TrackProposals {
  constructor(app) {
    this.app = app;
    this.tracks = []; // the API's answer, doubtful first
    this.loaded = false;
    this.decisions = new Map(); // key -> {decision: "accepted" | "rejected", track_id}
    this.localSince = new Map(); // decisions made here while the answer was on its way
    this.highlighted = null; // key of the highlighted track
  }

  enabled() { return this.app.features.has("tracks"); }

  // Fetched once, after the first frame is on screen; the decisions of the server, then those
  // still in the save queue, then those made while the answer was on its way.
  async load() {
    const app = this.app;
    if (!this.enabled() || this.loaded) return;
    $("track-panel").hidden = false;
    let answer;
    for (let attempt = 0; ; attempt++) {
      try { answer = await app.api.get("track-proposals/"); break; } catch (err) {
        if (attempt >= 4) { $("track-count").textContent = `(not loaded: ${err.message})`; return; }
        await new Promise((r) => setTimeout(r, 1000 * 2 ** attempt));
      }
    }
    this.tracks = answer;
    const decided = new Map();
    const put = (key, d) => { if (d) decided.set(key, { decision: d.decision, track_id: d.track_id ?? null }); else decided.delete(key); };
    for (const t of answer) if (t.decision) put(t.key, t);
    for (const e of app.sync.events) if (TRACK_EVENTS.includes(e.kind)) put(e.data.track_key, decisionOfEvent(e));
    for (const [key, d] of this.localSince) put(key, d);
    this.localSince.clear();
    this.decisions = decided;
    this.loaded = true;
    app.refresh();
  }

  byKey(key) { return this.tracks.find((t) => t.key === key) || null; }

  decision(key) { return this.decisions.get(key) || null; }

  setDecision(key, d) {
    if (d) this.decisions.set(key, { decision: d.decision, track_id: d.track_id ?? null });
    else this.decisions.delete(key);
    if (!this.loaded) this.localSince.set(key, d);
  }

  undecided() { return this.tracks.filter((t) => !this.decisions.has(t.key)); }

  // The track's box on a frame, or null.
  boxOn(t, frame) {
    const f = t.frames.find((x) => x.frame === frame);
    return f ? f.box : null;
  }

  // The undecided tracks shown on this frame (not where a box of the worker covers them already).
  visible() {
    const app = this.app;
    if (!this.enabled() || !this.loaded || app.readOnly || app.frame === undefined) return [];
    const boxes = app.store.live(app.frame);
    const out = [];
    for (const t of this.undecided()) {
      const box = this.boxOn(t, app.frame);
      if (box && !boxes.some((b) => footprintsOverlap(b.box, box))) out.push({ ...t, box });
    }
    return out;
  }

  current() {
    const t = this.highlighted === null ? null : this.byKey(this.highlighted);
    return t && !this.decisions.has(t.key) ? t : null;
  }

  className(t) {
    const app = this.app;
    return t.class_name && app.ontology.includes(t.class_name) ? t.class_name : app.lastClass;
  }

  label(t) {
    const span = t.frames.length ? `${t.frames[0].frame}–${t.frames[t.frames.length - 1].frame}` : "–";
    return `${t.class_name || "other class"} · ${Math.round(t.confidence * 100)}% · frames ${span}`;
  }

  // --- keys ------------------------------------------------------------------------------------

  // Shift+N: the next undecided track, doubtful first, on the nearest frame where it is.
  async next() {
    const app = this.app;
    if (!this.loaded) { toast("The track proposals are still loading."); return; }
    const list = this.undecided();
    if (!list.length) { toast(this.tracks.length ? "Every track is decided: nothing left to check." : "This task has no track proposals."); return; }
    const i = list.findIndex((t) => t.key === this.highlighted);
    await this.goTo(list[(i + 1) % list.length], list);
  }

  // Go to a frame where the track is (this one if it is here, else the nearest) and highlight it.
  async goTo(t, list = this.undecided()) {
    const app = this.app;
    const frames = t.frames.map((f) => f.frame);
    if (!frames.length) return;
    if (!frames.includes(app.frame)) {
      const near = frames.reduce((a, b) => (Math.abs(b - app.frame) < Math.abs(a - app.frame) ? b : a));
      await app.frames.goto(near);
    }
    const d = this.decision(t.key);
    if (d) {
      const mine = d.track_id !== null && app.store.byTrack(app.frame, d.track_id);
      if (mine) app.select(mine.uid);
      toast(d.decision === "accepted" ? `Track accepted as #${d.track_id}.` : "This track is rejected (Ctrl+Z undoes it).");
      return;
    }
    this.highlighted = t.key;
    app.proposals.highlighted = null;
    app.select(null); // refreshes: the views and the hint line show the highlight
    const box = this.boxOn(t, app.frame);
    if (box) app.viewer.reveal(box);
    const k = list.findIndex((x) => x.key === t.key);
    toast(`Track ${k + 1} of ${list.length} undecided (doubtful first): ${this.label(t)}. `
      + `Shift+Enter accepts it on all ${t.frames.length} frame(s), Shift+X rejects it, Shift+N goes to the next.`, "", 6000);
  }

  // Shift+Enter: the highlighted track's boxes on all its frames, one new track id, one undo step.
  accept() {
    const app = this.app;
    const t = this.current();
    if (!t) { toast("Highlight a track first (Shift+N, or click a coloured track box), then press Shift+Enter."); return; }
    if (!app.writable()) return;
    const trackId = app.store.nextTrackId(), className = this.className(t);
    const changes = [], kept = [];
    for (const f of t.frames) {
      if (app.store.live(f.frame).some((b) => footprintsOverlap(b.box, f.box))) { kept.push(f.frame); continue; } // the worker's box there stays
      changes.push({ uid: newUid(), before: null, after: { frame: f.frame, track_id: trackId, class_name: className, source: "track",
                                                           locked: false, deleted: false, interpolated: true, box: f.box.slice() } });
    }
    if (!changes.length) { toast("Every frame of this track has a box already: nothing to accept (Shift+X rejects it)."); return; }
    const decision = { decision: "accepted", track_id: trackId };
    this.highlighted = null;
    this.setDecision(t.key, decision);
    app.writeAll(`accept track ${className} #${trackId} (${changes.length} frames)`, changes,
                 [{ key: t.key, before: null, after: decision }]);
    this.record(t.key, decision, changes.map((c) => c.after.frame));
    app.action("accept_track", changes.length === 1 ? changes[0].uid : null, { track: t.key, boxes: changes.length });
    app.lastClass = className;
    const here = changes.find((c) => c.after.frame === app.frame);
    if (here) app.select(here.uid); else app.refresh();
    toast(`Track accepted as ${className} #${trackId} on ${changes.length} frame(s)`
      + `${kept.length ? ` (frame(s) ${kept.join(", ")} kept your box)` : ""}: edit a box and the frames around it follow.`, "", 6000);
  }

  // Shift+X: the highlighted track is hidden (one undo step).
  reject() {
    const app = this.app;
    const t = this.current();
    if (!t) { toast("Highlight a track first (Shift+N, or click a coloured track box), then press Shift+X."); return; }
    if (!app.writable()) return;
    const decision = { decision: "rejected", track_id: null };
    this.highlighted = null;
    this.setDecision(t.key, decision);
    app.writeAll(`reject track ${t.class_name || "of another class"} (${Math.round(t.confidence * 100)}%)`, [],
                 [{ key: t.key, before: null, after: decision }]);
    this.record(t.key, decision);
    app.action("reject_track", null, { track: t.key }); // a decision the worker made: effort like any other
    app.refresh();
    toast("Track rejected: hidden on all its frames (Ctrl+Z brings it back).");
  }

  // Undo / redo of a step with marks: each track's decision as it was ("before") or as it became ("after").
  applyMarks(marks, side) {
    for (const m of marks || []) {
      const d = m[side] || null;
      this.setDecision(m.key, d);
      const t = this.byKey(m.key);
      const frames = d && d.decision === "accepted" ? this.app.store.allLive().filter((b) => b.track_id === d.track_id).map((b) => b.frame) : [];
      this.record(m.key, d, frames.length ? frames.sort((a, b) => a - b) : (t ? t.frames.map((f) => f.frame) : []));
      if (this.highlighted === m.key && d) this.highlighted = null;
    }
  }

  record(key, d, frames = []) {
    const app = this.app;
    if (!d) app.sync.addEvent("track_reopen", { frame: app.frame, data: { track_key: key } });
    else if (d.decision === "rejected") app.sync.addEvent("track_reject", { frame: app.frame, data: { track_key: key } });
    else app.sync.addEvent("track_accept", { frame: app.frame, data: { track_key: key, track_id: d.track_id, frames } });
  }

  // --- an edit of an accepted box -----------------------------------------------------------------

  // The changes to the frames around an edited box of an accepted track ([{uid, before, after}]):
  // the edit's change spread over the track's interpolated boxes, decaying linearly to zero at the
  // nearest keyframe (a box the worker made or touched) and held in full where no keyframe is on that
  // side (a pre-label's error is mostly the track's own: a rigid object's size, the centre of a side
  // the scanner never saw; sane/effort/autotracks.py models the same rule).
  refit(cur, after) {
    if (cur.source !== "track" || after.deleted || cur.deleted || after.track_id !== cur.track_id) return [];
    if (cur.box.every((v, i) => Math.abs(v - after.box[i]) < 1e-9)) return [];
    const boxes = this.app.tracks.trackBoxes(cur.track_id);
    const out = [];
    for (const dir of [-1, 1]) {
      const side = boxes.filter((b) => (b.frame - cur.frame) * dir > 0);
      if (dir < 0) side.reverse(); // nearest first
      if (!side.length) continue;
      const stop = side.findIndex((b) => !b.interpolated);
      const span = stop >= 0 ? Math.abs(side[stop].frame - cur.frame) : Infinity; // to the keyframe; none: held
      for (const b of side.slice(0, stop >= 0 ? stop : side.length)) {
        const w = 1 - Math.abs(b.frame - cur.frame) / span;
        if (w <= 0 || b.locked) continue;
        out.push({ uid: b.uid, before: stateOf(b), after: { ...stateOf(b), box: spreadChange(b.box, cur.box, after.box, w) } });
      }
    }
    return out;
  }

  // --- drawing and the list -------------------------------------------------------------------------

  // A click in the bird's-eye view at (x, y): highlights the track there; false when none is.
  highlightAt(x, y) {
    const t = this.visible().find((q) => contains(q.box, x, y, q.box[2], 0.2));
    if (!t) return false;
    this.highlighted = t.key;
    this.app.proposals.highlighted = null;
    this.app.select(null);
    toast(`Track ${this.label(t)}: Shift+Enter accepts it on all its frames, Shift+X rejects it.`);
    return true;
  }

  clearHighlight() {
    this.highlighted = null;
    this.app.refresh();
  }

  render() {
    const app = this.app;
    if (!app.viewer) return;
    const shown = this.visible();
    if (this.highlighted !== null && !this.current()) this.highlighted = null;
    app.viewer.setTrackProposals(shown.map((t) => ({ key: t.key, box: t.box, color: confidenceColor(t.confidence),
                                                     label: `track · ${t.class_name || "other class"} ${Math.round(t.confidence * 100)}%` })),
                                 this.highlighted);
    if (!this.enabled()) return;
    $("track-panel").hidden = app.readOnly && !this.tracks.length;
    this.renderList();
  }

  renderList() {
    const list = $("track-list");
    if (!this.loaded) return;
    const open = this.undecided().length;
    $("track-count").textContent = this.tracks.length ? `(${open} to check of ${this.tracks.length})` : "(none in this task)";
    $("btn-next-track").disabled = !open || this.app.readOnly;
    $("btn-accept-track").disabled = !this.current() || this.app.readOnly;
    $("btn-reject-track").disabled = !this.current() || this.app.readOnly;
    list.textContent = "";
    for (const t of this.tracks) {
      const d = this.decision(t.key);
      const li = document.createElement("li");
      li.dataset.key = t.key;
      li.classList.toggle("highlighted", t.key === this.highlighted);
      li.classList.toggle("doubtful", !d && t.confidence < DOUBTFUL_BELOW);
      li.classList.toggle("decided", !!d);
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = `#${confidenceColor(t.confidence).toString(16).padStart(6, "0")}`;
      const name = document.createElement("span");
      name.textContent = this.label(t);
      const meta = document.createElement("span");
      meta.className = "meta";
      meta.textContent = d ? (d.decision === "accepted" ? `accepted #${d.track_id}` : "rejected")
        : t.confidence < DOUBTFUL_BELOW ? "doubtful" : "to check";
      li.append(sw, name, meta);
      li.onclick = () => this.goTo(t);
      list.appendChild(li);
    }
  }

  debug() {
    return { loaded: this.loaded, highlighted: this.highlighted, shown: this.visible().map((t) => t.key),
             tracks: this.tracks.map((t) => ({ key: t.key, confidence: t.confidence, class_name: t.class_name,
                                               frames: t.frames.map((f) => f.frame), ...(this.decision(t.key) || { decision: null, track_id: null }) })) };
  }
}

function decisionOfEvent(e) {
  if (e.kind === "track_accept") return { decision: "accepted", track_id: e.data.track_id };
  if (e.kind === "track_reject") return { decision: "rejected", track_id: null };
  return null;
}
