// Autosave: every box write and event goes into a queue kept in localStorage, sent in order in
// batches (POST sync/), retried with backoff while the network is down. Nothing is lost when the
// tab closes: the next page load finds the queue, drops what the server already has, and sends the rest.

import { ApiError, NetworkError } from "../common/api.js";
import { newUid } from "./store.js";

const MAX_OPS = 100, MAX_EVENTS = 300;

export class SyncQueue {
  constructor(api, assignmentId, handlers) {
    this.api = api;
    this.key = `sane:queue:v1:${assignmentId}`;
    this.handlers = handlers; // onResult(result, op), onStatus(info), onFatal(message)
    this.ops = [];
    this.events = [];
    this.inFlight = new Set();
    this.running = null;
    this.failures = 0;
    this.timer = null;
    this.paused = false;
    this.lastError = "";
    this.load();
    window.addEventListener("online", () => { this.failures = 0; this.schedule(0); });
  }

  load() {
    try {
      const saved = JSON.parse(localStorage.getItem(this.key) || "null");
      if (saved) { this.ops = saved.ops || []; this.events = saved.events || []; }
    } catch { /* a corrupt entry is dropped */ }
  }

  persist() {
    try {
      localStorage.setItem(this.key, JSON.stringify({ ops: this.ops, events: this.events }));
    } catch (err) {
      this.lastError = "this device's storage is full: changes are kept in memory only";
    }
  }

  pending() { return this.ops.length; }

  status() {
    return { pending: this.ops.length, events: this.events.length, running: !!this.running,
             failures: this.failures, paused: this.paused, error: this.lastError };
  }

  emit() { this.handlers.onStatus && this.handlers.onStatus(this.status()); }

  lastQueued(uid) {
    for (let i = this.ops.length - 1; i >= 0; i--) if (this.ops[i].uid === uid) return this.ops[i];
    return null;
  }

  hasQueued(uid) { return this.ops.some((o) => o.uid === uid); }

  enqueueCreate(uid, state) {
    this.ops.push({ id: newUid(), op: "create", uid, state, base: null, result: 1,
                    client_time: new Date().toISOString() });
    this.changed();
    return 1;
  }

  // Returns the version the box will have once this write is stored.
  enqueueUpdate(uid, base, state) {
    const last = this.lastQueued(uid);
    const now = new Date().toISOString();
    if (last && !this.inFlight.has(last.id) && !last.sealed && (last.op === "update" || !state.deleted)) {
      // not sent yet: one write carries both (a drag or a held key is one save)
      last.state = { ...last.state, ...state };
      last.client_time = now;
      this.changed();
      return last.result;
    }
    this.ops.push({ id: newUid(), op: "update", uid, base, state, result: base + 1, client_time: now });
    this.changed();
    return base + 1;
  }

  addEvent(kind, { frame = null, box = null, data = {} } = {}) {
    this.events.push({ uid: newUid(), kind, frame, box, data, client_time: new Date().toISOString() });
    if (this.events.length > 5000) this.events.splice(0, this.events.length - 5000);
    this.persist();
    this.schedule(4000);
  }

  dropUid(uid) {
    this.ops = this.ops.filter((o) => o.uid !== uid || this.inFlight.has(o.id));
    this.persist();
  }

  clear() { this.ops = []; this.events = []; this.persist(); this.emit(); }

  changed() {
    this.persist();
    this.emit();
    this.schedule(250);
  }

  schedule(ms) {
    if (this.paused) return;
    if (this.timer) {
      if (ms >= this.timerMs) return;
      clearTimeout(this.timer);
    }
    this.timerMs = ms;
    this.timer = setTimeout(() => { this.timer = null; this.flush(); }, ms);
  }

  // Send everything queued; resolves when the queue is empty or sending failed (see status()).
  flush() {
    if (this.running) return this.running;
    if (this.paused) return Promise.resolve();
    this.running = this.run().finally(() => { this.running = null; this.emit(); });
    this.emit();
    return this.running;
  }

  async run() {
    while (!this.paused && (this.ops.length || this.events.length)) {
      const ops = this.ops.slice(0, MAX_OPS), events = this.events.slice(0, MAX_EVENTS);
      this.inFlight = new Set(ops.map((o) => o.id));
      let res;
      try {
        res = await this.api.post("sync/", {
          ops: ops.map(({ id, op, uid, base, state, client_time }) => ({ id, op, uid, base, state, client_time })),
          events,
        });
      } catch (err) {
        this.inFlight = new Set();
        if (err instanceof ApiError && (err.status === 401 || err.status === 403)) {
          this.paused = true;
          this.handlers.onFatal && this.handlers.onFatal(err.message);
          return;
        }
        if (err instanceof ApiError && err.status === 400) {
          // the batch itself was refused (a malformed event or write): drop the events first, then
          // the first write, so the rest can go
          if (events.length) { const sent = new Set(events.map((e) => e.uid)); this.events = this.events.filter((e) => !sent.has(e.uid)); }
          else this.ops.shift();
          this.lastError = `a change could not be saved: ${err.message}`;
          this.persist();
          continue;
        }
        this.failures += 1;
        this.lastError = err instanceof NetworkError ? "offline" : `server error (${err.status || "?"})`;
        this.schedule(Math.min(30000, 1000 * 2 ** Math.min(this.failures, 5)));
        return;
      }
      this.failures = 0;
      this.lastError = "";
      this.inFlight = new Set();
      // an op refused with 400 comes back in results (onResult shows it) and is dropped like the rest
      const sentOps = new Set(ops.map((o) => o.id)), sentEvents = new Set(events.map((e) => e.uid));
      this.ops = this.ops.filter((o) => !sentOps.has(o.id));
      this.events = this.events.filter((e) => !sentEvents.has(e.uid));
      this.persist();
      // a refused event is dropped (it would be refused again), its reason shown in the save status
      const refused = res.events_refused || [];
      if (refused.length) this.lastError = `${refused.length} event(s) could not be saved: ${refused[0].detail}`;
      const byId = new Map(ops.map((o) => [o.id, o]));
      for (const r of res.results || []) this.handlers.onResult(r, byId.get(r.id));
      this.emit();
    }
  }

  // Best effort when the page goes away (the queue stays in localStorage either way).
  flushOnExit() {
    if (!this.ops.length && !this.events.length) return;
    for (const op of this.ops.slice(0, 50)) op.sealed = true; // may be stored already: never merge into it
    this.persist();
    const body = { ops: this.ops.slice(0, 50).map(({ id, op, uid, base, state, client_time }) => ({ id, op, uid, base, state, client_time })),
                   events: this.events.slice(0, 100) };
    if (JSON.stringify(body).length > 60000) return;
    this.api.post("sync/", body, { keepalive: true }).catch(() => {});
  }
}
