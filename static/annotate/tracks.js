// Whole-track edits: keyframe interpolation (K fills the frames between the selected box and the
// track's nearest keyframes; Shift+K confirms the track's interpolated boxes), and one size per
// track (U gives the selected box's size to every box of its track; Shift+U takes the size of the
// track's best-seen frames from the server). Each is one undo step, written through the sync queue.
//
// A keyframe is a box of the track the worker made or touched (not interpolated). An interpolated
// box is drawn dashed and listed until the worker edits it (any edit clears the mark) or confirms it.

import { NetworkError } from "../common/api.js";
import { newUid, stateOf } from "./store.js";
import { busy, toast } from "./ui.js";

// The box with the size `size` ([l, w, h]), its bottom kept (its footprint centred as before).
export function withSize(box, size) {
  const b = box.slice();
  b[2] = b[2] - b[5] / 2 + size[2] / 2;
  b[3] = size[0]; b[4] = size[1]; b[5] = size[2];
  return b;
}

export class TrackTools {
  constructor(app) { this.app = app; }

  // The live boxes of a track on every frame, by frame.
  trackBoxes(trackId) {
    return this.app.store.allLive().filter((b) => b.track_id === trackId).sort((a, b) => a.frame - b.frame);
  }

  interpolatedFrames(trackId) {
    return this.trackBoxes(trackId).filter((b) => b.interpolated).map((b) => b.frame);
  }

  method() {
    const t = this.app.settings.tracker;
    if (["motion", "guided"].includes(t) && this.app.trackers.includes(t)) return t;
    return this.app.trackers.includes("guided") ? "guided" : "motion";
  }

  // K: fill the frames between the selected box and the track's nearest keyframe before it and
  // after it (where frames lie between). Boxes there that the worker made stay; missing ones are
  // created and still-interpolated ones replaced, all marked interpolated.
  async interpolate() {
    const app = this.app;
    const sel = app.selected();
    if (!sel) { toast("Select a box of the track on a keyframe first."); return; }
    if (!app.writable()) return;
    if (sel.interpolated) { toast("This box is interpolated: edit it or confirm it (Shift+K) to make it a keyframe."); return; }
    const boxes = this.trackBoxes(sel.track_id);
    const keys = boxes.filter((b) => !b.interpolated);
    const before = keys.filter((b) => b.frame < sel.frame).pop();
    const after = keys.find((b) => b.frame > sel.frame);
    const spans = [before, after].filter((k) => k && Math.abs(k.frame - sel.frame) >= 2);
    if (!spans.length) {
      toast(`Track #${sel.track_id} needs a second keyframe with frames between: box the object on another frame `
        + "(select this box, go there, one-click it or draw it with the same track id), then press K.", "", 7000);
      return;
    }
    busy(`Interpolating track #${sel.track_id}…`);
    const method = this.method(), results = [];
    try {
      for (const k of spans) {
        results.push(await app.api.post(`frames/${sel.frame}/interpolate/`, { track_id: sel.track_id, to_frame: k.frame, box: sel.box,
                                                                              to_box: k.box, method }));
      }
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "Interpolation needs the server (offline)." : `Not interpolated: ${err.message}`, "error");
      return;
    }
    busy(null);
    const changes = [];
    let kept = 0;
    for (const res of results) {
      for (const fb of res.boxes) {
        const there = app.store.byTrack(fb.frame, sel.track_id);
        if (there && !there.interpolated) { kept++; continue; } // the worker's own box is never overwritten
        if (there && there.locked) { kept++; continue; }
        const after = { frame: fb.frame, track_id: sel.track_id, class_name: sel.class_name, source: "tracked", locked: false,
                        deleted: false, interpolated: true, box: fb.box };
        changes.push(there ? { uid: there.uid, before: stateOf(there), after: { ...stateOf(there), box: fb.box, interpolated: true } }
          : { uid: newUid(), before: null, after });
      }
    }
    const frames = results.map((r) => `${r.from_frame}–${r.to_frame}`).join(" and ");
    app.writeAll(`interpolate track #${sel.track_id} (frames ${frames})`, changes);
    if (changes.length) app.action("carry", null, { op: "interpolate", method, boxes: changes.length });
    const sensor = results.some((r) => r.frame === "sensor") ? " No ego poses: interpolated in the sensor frame." : "";
    toast(`${changes.length} box(es) interpolated between keyframes ${frames} (dashed until you check them: edit, or Shift+K confirms)`
      + `${kept ? `; ${kept} of your boxes kept` : ""}.${sensor}`, "", 6000);
    app.refresh();
  }

  // Shift+K: the track's interpolated boxes are checked: they lose the mark (one undo step).
  confirm() {
    const app = this.app;
    const sel = app.selected();
    if (!sel) { toast("Select a box of the track first."); return; }
    if (!app.writable()) return;
    const list = this.trackBoxes(sel.track_id).filter((b) => b.interpolated);
    if (!list.length) { toast(`Track #${sel.track_id} has no interpolated boxes.`); return; }
    app.writeAll(`confirm ${list.length} interpolated box(es) of track #${sel.track_id}`,
                 list.map((b) => ({ uid: b.uid, before: stateOf(b), after: { ...stateOf(b), interpolated: false } })));
    app.action("key", list.length === 1 ? list[0].uid : null, { op: "confirm", boxes: list.length });
    toast(`${list.length} box(es) of track #${sel.track_id} confirmed.`);
    app.refresh();
  }

  // Give `size` to the track's boxes (`sizes`: uid -> box, else each box withSize); locked boxes stay.
  applySizes(trackId, label, boxFor) {
    const app = this.app;
    const changes = [];
    let locked = 0;
    for (const b of this.trackBoxes(trackId)) {
      const box = boxFor(b);
      if (!box) continue;
      const after = { ...stateOf(b), box };
      if (after.box.every((v, i) => Math.abs(v - b.box[i]) < 1e-9)) continue;
      if (b.locked) { locked++; continue; }
      changes.push({ uid: b.uid, before: stateOf(b), after });
    }
    app.writeAll(label, changes);
    if (changes.length) app.action("key", null, { op: "track_size", boxes: changes.length });
    return { changed: changes.length, locked };
  }

  // U: the selected box's length, width and height for every box of its track.
  sizeToTrack() {
    const app = this.app;
    const sel = app.selected();
    if (!sel) { toast("Select a box first: its size goes to the whole track."); return; }
    if (!app.writable()) return;
    const size = sel.box.slice(3, 6);
    const { changed, locked } = this.applySizes(sel.track_id, `size of track #${sel.track_id}`,
                                                (b) => (b.uid === sel.uid ? null : withSize(b.box, size)));
    toast(changed ? `${changed} box(es) of track #${sel.track_id} now ${size.map((v) => v.toFixed(2)).join(" × ")} m`
      + `${locked ? ` (${locked} locked kept)` : ""}.` : `Track #${sel.track_id}: no other box to resize${locked ? ` (${locked} locked)` : ""}.`);
    app.refresh();
  }

  // Shift+U: the track's size from its best-seen frames (the most points inside, the nearest), for every box.
  async bestSize() {
    const app = this.app;
    const sel = app.selected();
    if (!sel) { toast("Select a box of the track first."); return; }
    if (!app.writable()) return;
    const boxes = this.trackBoxes(sel.track_id);
    busy(`Sizing track #${sel.track_id} from its best-seen frames…`);
    let res;
    try {
      res = await app.api.post("track-size/", { boxes: boxes.map((b) => ({ frame: b.frame, box: b.box })) });
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "This needs the server (offline)." : `Not sized: ${err.message}`, "error");
      return;
    }
    busy(null);
    const byFrame = new Map(res.boxes.map((b) => [b.frame, b.box]));
    const { changed, locked } = this.applySizes(sel.track_id, `best-seen size of track #${sel.track_id}`,
                                                (b) => byFrame.get(b.frame) || null);
    toast(`Track #${sel.track_id}: ${res.size.map((v) => v.toFixed(2)).join(" × ")} m from its best-seen frames; `
      + `${changed} box(es) changed${locked ? `, ${locked} locked kept` : ""}.`);
    app.refresh();
  }
}
