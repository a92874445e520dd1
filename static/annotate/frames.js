// Frames: loading a frame's points (decoded, indexed, the next one prefetched), moving between frames,
// the frame chips, and carrying boxes to the next frame with the tracker (or T: here again).

import { NetworkError } from "../common/api.js";
import { PointIndex } from "../common/geometry.js";
import { decodePayload } from "../common/payload.js";
import { newUid, sameState, stateOf } from "./store.js";
import { $, busy, toast } from "./ui.js";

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

  async show(index) {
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
    }
    this.visited.add(index);
    app.sync.addEvent("frame_view", { frame: index, data: { points: data.decoded.count, bytes: data.bytes } });
    app.refresh();
    this.updateUi();
    app.proposals.load(index);
    for (const k of [...this.cache.keys()]) if (Math.abs(k - index) > 2) this.cache.delete(k);
    const next = index + 1;
    if (next <= this.info.frame_end && !this.cache.has(next)) this.load(next).catch(() => {});
    return true;
  }

  async goto(index) {
    if (index < this.info.frame_start || index > this.info.frame_end || index === this.app.frame) return;
    await this.show(index);
  }

  async next() {
    const app = this.app;
    if (app.frame >= this.info.frame_end) {
      toast(this.unvisited().length ? "This is the last frame; some frames are not visited yet." : "Last frame. Submit when you are done (Ctrl+Enter).");
      return;
    }
    const from = app.frame, to = from + 1;
    if (app.writable()) {
      const here = app.store.live(from), there = app.store.live(to);
      const have = new Set(there.map((b) => b.track_id));
      const carry = here.filter((b) => !have.has(b.track_id));
      if (carry.length) await this.carry(from, carry, there.map((b) => b.box), new Map(), `carry ${carry.length} box(es) to frame ${to}`);
    }
    await this.show(to);
  }

  async prev() {
    if (this.app.frame <= this.info.frame_start) { toast("This is the first frame."); return; }
    await this.show(this.app.frame - 1);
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

  // Track `boxes` from frame `from` to the next one (the server's tracker, one the configuration
  // allows); a box of `replace` (track id -> box there) is moved, any other track gets a new box.
  // One undo step, one "carry" action.
  async carry(from, boxes, obstacles, replace, label) {
    const app = this.app;
    const method = app.trackers.includes(app.settings.tracker) ? app.settings.tracker : "copy";
    busy(`Carrying ${boxes.length} box(es) (${method})…`);
    let res;
    try {
      res = await app.api.post(`frames/${from}/track/`, {
        method, boxes: boxes.map((b) => ({ track_id: b.track_id, box: b.box })), obstacles,
      });
    } catch (err) {
      busy(null);
      toast(err instanceof NetworkError ? "Offline: boxes were not carried. Press T on the next frame to try again."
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
                                                              source: "tracked", locked: false, deleted: false, box: tb.box } });
      }
    }
    app.writeAll(label, changes);
    if (changes.length) app.action("carry", changes.length === 1 ? changes[0].uid : null, { method, boxes: changes.length });
    app.refresh();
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
    $("frame-label").textContent = `Frame ${pos} / ${n}`;
    $("btn-prev").disabled = app.frame <= this.info.frame_start;
    $("btn-next").disabled = app.frame >= this.info.frame_end;
    for (const li of $("frame-chips").children) {
      const i = Number(li.dataset.index);
      li.classList.toggle("visited", this.visited.has(i));
      li.classList.toggle("current", i === app.frame);
    }
  }
}
