// The boxes the tool holds (all frames of the assignment) and the undo/redo history of every edit.
//
// Every edit is a list of {uid, before, after} box states; undo writes the "before" states back
// through the same path as any edit (so they are saved and versioned like everything else).

export const STATE_KEYS = ["frame", "track_id", "class_name", "source", "locked", "deleted", "interpolated", "box"];

// interpolated: filled between two keyframes (tracks.js) and not yet touched or confirmed.
const BOOLEAN_KEYS = new Set(["locked", "deleted", "interpolated"]);

export function stateOf(b) {
  return { frame: b.frame, track_id: b.track_id, class_name: b.class_name, source: b.source,
           locked: !!b.locked, deleted: !!b.deleted, interpolated: !!b.interpolated, box: b.box.slice() };
}

export function sameState(a, b) {
  if (!a || !b) return false;
  for (const k of STATE_KEYS) {
    if (k === "box") {
      for (let i = 0; i < 7; i++) if (Math.abs(a.box[i] - b.box[i]) > 1e-7) return false;
    } else if (BOOLEAN_KEYS.has(k) ? !!a[k] !== !!b[k] : a[k] !== b[k]) return false; // a state kept before "interpolated" lacks it
  }
  return true;
}

export function newUid() {
  if (crypto.randomUUID) return crypto.randomUUID();
  const b = crypto.getRandomValues(new Uint8Array(16));
  b[6] = (b[6] & 0x0f) | 0x40; b[8] = (b[8] & 0x3f) | 0x80;
  const h = [...b].map((x) => x.toString(16).padStart(2, "0")).join("");
  return `${h.slice(0, 8)}-${h.slice(8, 12)}-${h.slice(12, 16)}-${h.slice(16, 20)}-${h.slice(20)}`;
}

export class BoxStore {
  constructor() {
    this.boxes = new Map(); // uid -> {uid, version, ...state}
    this.listeners = [];
  }

  onChange(fn) { this.listeners.push(fn); }
  emit(uids) { for (const fn of this.listeners) fn(uids); }

  load(list) {
    for (const b of list) this.boxes.set(b.uid, { ...stateOf(b), uid: b.uid, version: b.version });
  }

  get(uid) { return this.boxes.get(uid); }

  live(frame) {
    const out = [];
    for (const b of this.boxes.values()) if (!b.deleted && b.frame === frame) out.push(b);
    out.sort((a, b) => a.track_id - b.track_id);
    return out;
  }

  allLive() { return [...this.boxes.values()].filter((b) => !b.deleted); }

  nextTrackId() {
    let top = -1;
    for (const b of this.boxes.values()) top = Math.max(top, b.track_id);
    return top + 1;
  }

  byTrack(frame, trackId) {
    for (const b of this.boxes.values()) if (!b.deleted && b.frame === frame && b.track_id === trackId) return b;
    return null;
  }

  // Local change (the sync queue decides the versions); returns the stored record.
  put(uid, state, version) {
    const rec = { ...stateOf(state), uid, version };
    this.boxes.set(uid, rec);
    return rec;
  }

  remove(uid) { this.boxes.delete(uid); }
}

// How many undo and redo steps outlive a reload (each side); localStorage also holds the save queue.
const KEPT_STEPS = 100;

export class History {
  // storageKey: where the steps are kept so that a reload or a closed tab keeps the undo history.
  constructor(limit = 500, storageKey = null) {
    this.done = [];
    this.undone = [];
    this.limit = limit;
    this.key = storageKey;
  }

  // changes: [{uid, before (state or null when created), after}]; entries with the same mergeKey
  // made within mergeMs of each other become one (a held key is one undo step). marks: decisions
  // about track proposals the step makes ([{key, before, after}], each a decision or null), undone with it.
  push(label, changes, mergeKey = null, mergeMs = 900, marks = null) {
    const now = performance.now();
    const top = this.done[this.done.length - 1];
    if (mergeKey && top && top.mergeKey === mergeKey && now - top.at < mergeMs) {
      for (const c of changes) {
        const prev = top.changes.find((x) => x.uid === c.uid);
        if (prev) prev.after = c.after; else top.changes.push(c);
      }
      top.at = now;
    } else {
      this.done.push({ label, changes, mergeKey, at: now, ...(marks && marks.length ? { marks } : {}) });
      if (this.done.length > this.limit) this.done.shift();
    }
    this.undone = [];
    this.save();
  }

  canUndo() { return this.done.length > 0; }
  canRedo() { return this.undone.length > 0; }

  popUndo() {
    const e = this.done.pop();
    if (e) this.undone.push(e);
    this.save();
    return e;
  }

  popRedo() {
    const e = this.undone.pop();
    if (e) this.done.push(e);
    this.save();
    return e;
  }

  clear() {
    this.done = [];
    this.undone = [];
    if (this.key) try { localStorage.removeItem(this.key); } catch { /* nothing kept */ }
  }

  save() {
    if (!this.key) return;
    const keep = (list) => list.slice(-KEPT_STEPS).map((e) => ({ label: e.label, changes: e.changes, ...(e.marks ? { marks: e.marks } : {}) }));
    try {
      localStorage.setItem(this.key, JSON.stringify({ v: 1, done: keep(this.done), undone: keep(this.undone) }));
    } catch { /* storage full: the history stays in memory; the save queue matters more */ }
  }

  // The steps kept by an earlier page, if they still describe the boxes as they are now (another
  // device or a reviewer may have changed them since: then undoing them would overwrite that work,
  // so the history starts empty). Returns how many steps came back.
  restore(store) {
    if (!this.key) return 0;
    let saved;
    try { saved = JSON.parse(localStorage.getItem(this.key) || "null"); } catch { saved = null; }
    if (!saved || saved.v !== 1 || !Array.isArray(saved.done) || !Array.isArray(saved.undone)
        || ![...saved.done, ...saved.undone].every(validEntry)) {
      this.clear();
      return 0;
    }
    const expected = expectedNow(saved.done, saved.undone);
    for (const [uid, state] of expected) {
      const cur = store.get(uid);
      const gone = !cur || cur.deleted;
      if (state === null || state.deleted ? !gone : !(cur && sameState(cur, state))) {
        this.clear();
        return 0;
      }
    }
    const revive = (e) => ({ label: e.label, changes: e.changes, mergeKey: null, at: -Infinity, ...(e.marks ? { marks: e.marks } : {}) });
    this.done = saved.done.map(revive);
    this.undone = saved.undone.map(revive);
    return this.done.length + this.undone.length;
  }
}

function validState(s) {
  return s && typeof s === "object" && Array.isArray(s.box) && s.box.length === 7
    && s.box.every((v) => typeof v === "number" && Number.isFinite(v))
    && Number.isInteger(s.frame) && Number.isInteger(s.track_id) && typeof s.class_name === "string";
}

function validDecision(d) {
  return d === null || (d && typeof d === "object" && ["accepted", "rejected"].includes(d.decision));
}

function validEntry(e) {
  const marks = e && e.marks === undefined ? [] : e && e.marks;
  return e && typeof e.label === "string" && Array.isArray(e.changes) && Array.isArray(marks)
    && e.changes.length + marks.length > 0
    && e.changes.every((c) => c && typeof c.uid === "string" && validState(c.after)
      && (c.before === null || validState(c.before)))
    && marks.every((m) => m && Number.isInteger(m.key) && validDecision(m.before) && validDecision(m.after));
}

// Each box's state once every done step is applied and no undone one: the newest done step's
// "after", else (a box only undone steps touched) the "before" of the oldest of those.
function expectedNow(done, undone) {
  const out = new Map();
  for (let i = undone.length - 1; i >= 0; i--) {
    for (const c of undone[i].changes) if (!out.has(c.uid)) out.set(c.uid, c.before);
  }
  const fromDone = new Map();
  for (const e of done) for (const c of e.changes) fromDone.set(c.uid, c.after);
  for (const [uid, state] of fromDone) out.set(uid, state);
  return out;
}
