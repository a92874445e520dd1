// Frames: loading a frame's points (decoded, indexed, the next and previous ones prefetched), moving
// between frames, the frame chips, and carrying boxes with the tracker: → to the next frame, ← to the
// previous one (the boxes missing there), T here again, Shift+→ / Shift+← to the end / start of the
// task (each track until it stops, and the tool says where and why).
//
// A scene without ego poses is tracked, carried and interpolated in the sensor frame (the server
// says so in info.motion_frame and in each answer's `frame`): the sidebar says it once, and each
// carry's report and interpolation again, so a worker knows why a carried box may lag its object.

import { NetworkError } from "../common/api.js";
import { PointIndex } from "../common/geometry.js";
import { decodePayload } from "../common/payload.js";
import { newUid, sameState, stateOf } from "./store.js";
import { $, busy, toast } from "./ui.js";

export const SENSOR_FRAME_NOTE = "No ego poses in this scene: boxes are carried and interpolated in the sensor frame, "
  + "so the car's own motion shows as the objects' motion. Check each carried box.";
export const SENSOR_FRAME_SHORT = "no ego poses: carried in the sensor frame";

// The sidebar's note, where a tracker that moves boxes is offered on a scene without poses.
export function showPoseNote(info, trackers) {
  const el = $("pose-note");
  const moves = (trackers || []).some((t) => t !== "copy");
  el.textContent = SENSOR_FRAME_NOTE;
  el.hidden = !(moves && info.motion_frame === "sensor");
}

export class Frames {
  constructor(app) {
    this.app = app;
    this.cache = new Map(); // index -> promise of {decoded, index, bytes, ground}
    this.visited = new Set();
  }

  get info() { return this.app.info; }

  frameInfo(index) { return this.info.frames.find((f) => f.index === index); }

  async load(index) {
    if (this.cache.has(index)) return this.cache.get(index);
    const f = this.frameInfo(index);
    const promise = (async () => {
      const { buffer, bytes } = await this.app.api.points(f.points_url);
      const decoded = await decodePayload(buffer);
      this.app.metrics.payload_bytes[index] = bytes;
      const pts = decoded.positions;
      const zs = [];
      for (let i = 2; i < pts.length; i += 3 * 37) zs.push(pts[i]);
      zs.sort((a, b) => a - b);
      return { decoded, index: new PointIndex(pts, 1.0), bytes, ground: zs.length ? zs[Math.floor(zs.length * 0.1)] : -1.7 };
    })();
    this.cache.set(index, promise);
    try { return await promise; } catch (err) { this.cache.delete(index); throw err; }
  }

  // prefetch: load the frames beside it too (the first frame shows before any other loads).
  async show(index, { prefetch = true } = {}) {
    const app = this.app;
    busy(`Loading frame ${index}…`);
    let data;
    try {
      data = await this.load(index);
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "Offline: this frame is not loaded yet. Try again when back online." : `Cannot load frame ${index}: ${err.message}`, "error");
      return false;
    }
    busy(null);
    app.frame = index;
    app.current = data;
    app.viewer.setFrame(data.decoded);
    if (app.selectedUid && app.store.get(app.selectedUid)?.frame !== index) {
      const old = app.store.get(app.selectedUid);
      const same = old && app.store.byTrack(index, old.track_id);
      app.selectedUid = same ? same.uid : null;
      // the object has no box here yet: a one-click now joins its track (and takes its size)
      app.joinTrack = !same && old && !old.deleted ? { track_id: old.track_id, class_name: old.class_name } : null;
    } else if (app.joinTrack && app.store.byTrack(index, app.joinTrack.track_id)) app.joinTrack = null;
    this.visited.add(index);
    app.sync.addEvent("frame_view", { frame: index, data: { points: data.decoded.count, bytes: data.bytes } });
    app.refresh();
    this.updateUi();
    app.proposals.load(index);
    for (const k of [...this.cache.keys()]) if (Math.abs(k - index) > 2) this.cache.delete(k);
    if (prefetch) this.prefetchAround(index);
    return true;
  }

  prefetchAround(index) {
    for (const near of [index + 1, index - 1]) {
      if (near >= this.info.frame_start && near <= this.info.frame_end && !this.cache.has(near)) this.load(near).catch(() => {});
    }
  }

  async goto(index) {
    if (index < this.info.frame_start || index > this.info.frame_end || index === this.app.frame) return;
    await this.show(index);
  }

  async next() {
    const app = this.app;
    if (app.frame >= this.info.frame_end) {
      toast(app.readOnly ? "This is the last frame." : this.unvisited().length ? "This is the last frame; some frames are not visited yet."
        : "Last frame. Submit when you are done (Ctrl+Enter).");
      return;
    }
    const from = app.frame, to = from + 1;
    if (!app.readOnly) { // read-only: only look at the next frame
      const here = app.store.live(from), there = app.store.live(to);
      const have = new Set(there.map((b) => b.track_id));
      const carry = here.filter((b) => !have.has(b.track_id));
      if (carry.length) await this.carry(from, carry, there.map((b) => b.box), new Map(), `carry ${carry.length} box(es) to frame ${to}`);
    }
    await this.show(to);
  }

  // ←: the mirror of →: the boxes missing on the previous frame are carried back there first.
  async prev() {
    const app = this.app;
    if (app.frame <= this.info.frame_start) { toast("This is the first frame."); return; }
    const from = app.frame, to = from - 1;
    if (!app.readOnly) {
      const here = app.store.live(from), there = app.store.live(to);
      const have = new Set(there.map((b) => b.track_id));
      const carry = here.filter((b) => !have.has(b.track_id));
      if (carry.length) await this.carry(from, carry, there.map((b) => b.box), new Map(), `carry ${carry.length} box(es) back to frame ${to}`, "backward");
    }
    await this.show(to);
  }

  // T: carry the previous frame's boxes here again; locked boxes here stay and block.
  async retrack() {
    const app = this.app;
    if (!app.writable()) return;
    if (app.frame <= this.info.frame_start) { toast("No previous frame to carry boxes from."); return; }
    const from = app.frame - 1;
    const here = app.store.live(app.frame), prev = app.store.live(from);
    const hereByTrack = new Map(here.map((b) => [b.track_id, b]));
    const prevTracks = new Set(prev.map((b) => b.track_id));
    const carry = prev.filter((b) => !(hereByTrack.get(b.track_id) || {}).locked);
    const obstacles = here.filter((b) => b.locked || !prevTracks.has(b.track_id)).map((b) => b.box);
    if (!carry.length) { toast("Nothing to carry: the previous frame has no unlocked boxes for this one."); return; }
    await this.carry(from, carry, obstacles, hereByTrack, `carry ${carry.length} box(es) again`);
  }

  method() { return this.app.trackers.includes(this.app.settings.tracker) ? this.app.settings.tracker : "copy"; }

  // Track `boxes` from frame `from` to the next one (direction "backward": the previous one) with
  // the server's tracker (one the configuration allows); a box of `replace` (track id -> box there)
  // is moved, any other track gets a new box. One undo step, one "carry" action.
  async carry(from, boxes, obstacles, replace, label, direction = "forward") {
    const app = this.app;
    const method = this.method();
    busy(`Carrying ${boxes.length} box(es) (${method})…`);
    let res;
    try {
      res = await app.api.post(`frames/${from}/track/`, {
        method, direction, boxes: boxes.map((b) => ({ track_id: b.track_id, box: b.box })), obstacles,
      });
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? `Offline: boxes were not carried.${direction === "forward" ? " Press T on the next frame to try again." : ""}`
        : `Boxes were not carried: ${err.message}`, "error");
      return;
    }
    busy(null);
    const changes = [];
    for (const tb of res.boxes) {
      const src = boxes.find((b) => b.track_id === tb.track_id);
      const old = replace.get(tb.track_id);
      if (old) {
        const after = { ...stateOf(old), box: tb.box };
        if (!sameState(old, after)) changes.push({ uid: old.uid, before: stateOf(old), after });
      } else {
        changes.push({ uid: newUid(), before: null, after: { frame: res.to_frame, track_id: tb.track_id, class_name: src.class_name,
                                                              source: "tracked", locked: false, deleted: false, interpolated: false, box: tb.box } });
      }
    }
    app.writeAll(label, changes);
    if (changes.length) app.action("carry", changes.length === 1 ? changes[0].uid : null, { method, boxes: changes.length, direction });
    app.refresh();
  }

  // Shift+→ (step 1) / Shift+← (step -1): every box of this frame carried frame by frame to the last
  // (first) frame of the task, each track until it stops (the object left, the fit became unsure,
  // or a box of the track is there already: that one is kept). The boxes are created through the
  // sync queue as one undo step; the sidebar's "Last carry" says where and why each track stopped.
  async carryToEnd(step) {
    const app = this.app;
    if (!app.writable()) return;
    const direction = step > 0 ? "forward" : "backward";
    const last = step > 0 ? this.info.frame_end : this.info.frame_start;
    if (app.frame === last) { toast(`This is the ${step > 0 ? "last" : "first"} frame: nothing to carry to.`); return; }
    const boxes = app.store.live(app.frame);
    if (!boxes.length) { toast("No boxes on this frame to carry."); return; }
    const limits = app.info.limits || {};
    const frames = Math.abs(last - app.frame);
    if (limits.track_max_boxes && boxes.length > limits.track_max_boxes) { toast(`At most ${limits.track_max_boxes} boxes can be carried at once.`, "error"); return; }
    const maxFrames = limits.carry_max_steps ? Math.max(1, Math.floor(limits.carry_max_steps / boxes.length)) : frames;
    const method = this.method(), from = app.frame;
    busy(`Carrying ${boxes.length} box(es) to the ${step > 0 ? "end" : "start"} of the task (${method})…`);
    let res;
    try {
      await app.sync.flush(); // the server keeps the carry off the boxes it has, and stops at a track's own
      res = await app.api.post(`frames/${from}/carry/`, { method, direction, max_frames: Math.min(frames, maxFrames),
                                                          boxes: boxes.map((b) => ({ track_id: b.track_id, box: b.box })) });
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "Offline: boxes were not carried." : `Boxes were not carried: ${err.message}`, "error");
      return;
    }
    busy(null);
    const byTrack = new Map(boxes.map((b) => [b.track_id, b]));
    const changes = [];
    for (const f of res.frames) {
      for (const tb of f.boxes) {
        if (app.store.byTrack(f.frame, tb.track_id)) continue; // made meanwhile: the worker's box stays
        changes.push({ uid: newUid(), before: null, after: { frame: f.frame, track_id: tb.track_id, class_name: byTrack.get(tb.track_id).class_name,
                                                              source: "tracked", locked: false, deleted: false, interpolated: false, box: tb.box } });
      }
    }
    const label = `carry ${boxes.length} box(es) to the ${step > 0 ? "end" : "start"}`;
    app.writeAll(label, changes);
    if (changes.length) app.action("carry", null, { method, boxes: changes.length, direction, op: "to_end" });
    const short = step > 0 && from + maxFrames < last ? ` (at most ${maxFrames} frames at once: press again on frame ${from + maxFrames})`
      : step < 0 && from - maxFrames > last ? ` (at most ${maxFrames} frames at once: press again on frame ${from - maxFrames})` : "";
    this.report(res, byTrack, short);
    toast(`${changes.length} box(es) created on ${res.frames.length} frame(s)${short}. See "Last carry" for where each track stopped.`, "", 6000);
    app.refresh();
  }

  // The sidebar's "Last carry": each track, the frames it reached, where it stopped and why.
  report(res, byTrack, note) {
    const list = $("carry-report");
    list.textContent = "";
    this.lastReport = res.tracks.map((t) => ({ ...t }));
    for (const t of res.tracks) {
      const b = byTrack.get(t.track_id);
      const li = document.createElement("li");
      li.dataset.track = t.track_id;
      li.dataset.reason = t.reason;
      const name = document.createElement("b");
      name.textContent = `${b ? b.class_name : "Box"} #${t.track_id}`;
      const first = res.from_frame + (res.direction === "forward" ? 1 : -1);
      const span = !t.carried ? "not carried" : t.carried === 1 ? `frame ${first}` : `frames ${first}–${t.last_frame}`;
      li.append(name, `: ${span} · ${t.message}`);
      if (t.stopped_at !== null) {
        li.classList.add("stopped");
        li.title = `Go to frame ${t.stopped_at}`;
        li.onclick = () => this.goto(Math.max(this.info.frame_start, Math.min(this.info.frame_end, t.last_frame ?? t.stopped_at)));
      }
      list.appendChild(li);
    }
    const where = res.frame === "sensor" && res.method !== "copy" ? ` · ${SENSOR_FRAME_SHORT}` : "";
    $("carry-note").textContent = `${res.direction === "forward" ? "→" : "←"} from frame ${res.from_frame} (${res.method})${where}${note}`;
    $("carry-note").dataset.frame = res.frame || "";
    $("carry-panel").hidden = false;
  }

  unvisited() {
    const out = [];
    for (let i = this.info.frame_start; i <= this.info.frame_end; i++) if (!this.visited.has(i)) out.push(i);
    return out;
  }

  // --- the frame bar ---------------------------------------------------------------------------

  buildChips() {
    const chips = $("frame-chips");
    chips.textContent = "";
    for (const f of this.info.frames) {
      const li = document.createElement("li");
      li.textContent = String(f.index);
      li.dataset.index = f.index;
      li.title = `frame ${f.index} (${f.frame_id})`;
      li.onclick = () => this.goto(f.index);
      chips.appendChild(li);
    }
  }

  updateUi() {
    const app = this.app, n = this.info.frames.length, pos = app.frame - this.info.frame_start + 1;
    // the frame's index, as the chips and every message name it, then where it is in the task
    $("frame-label").textContent = `Frame ${app.frame} · ${pos}/${n}`;
    $("frame-label").title = `Frame ${app.frame}: ${pos} of the task's ${n} frames (${this.info.frame_start}–${this.info.frame_end})`;
    $("btn-prev").disabled = app.frame <= this.info.frame_start;
    $("btn-next").disabled = app.frame >= this.info.frame_end;
    for (const li of $("frame-chips").children) {
      const i = Number(li.dataset.index);
      li.classList.toggle("visited", this.visited.has(i));
      li.classList.toggle("current", i === app.frame);
    }
  }
}
