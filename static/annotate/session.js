// The session around the edits: what the sync queue answers (saved, refused, the assignment closed),
// the save status, read-only mode, one tab at a time, and the activity events the timing uses.

import { newUid } from "./store.js";
import { $, toast } from "./ui.js";

export class Session {
  constructor(app) {
    this.app = app;
    this.lastActivity = 0;
  }

  bind() {
    const app = this.app, event = (kind) => app.sync.addEvent(kind, { frame: app.frame });
    window.addEventListener("pagehide", () => app.sync.flushOnExit());
    document.addEventListener("visibilitychange", () => event(document.hidden ? "hidden" : "visible"));
    window.addEventListener("blur", () => event("blur"));
    window.addEventListener("focus", () => event("focus"));
    let lastMove = 0;
    window.addEventListener("pointermove", () => { const t = performance.now(); if (t - lastMove > 1000) { lastMove = t; this.activity(); } });
    window.addEventListener("wheel", () => this.activity(), { passive: true });
  }

  activity() {
    const now = performance.now();
    if (now - this.lastActivity > 5000) {
      this.lastActivity = now;
      this.app.sync.addEvent("activity", { frame: this.app.frame });
    }
  }

  onSyncResult(r, op) {
    const app = this.app;
    if (r.status === 200 || r.status === 201) {
      const cur = app.store.get(r.uid);
      if (cur && !app.sync.hasQueued(r.uid) && r.box) cur.version = r.box.version;
      return;
    }
    if (r.closed) {
      app.sync.clear();
      app.history.clear();
      this.setReadOnly(r.detail);
      return;
    }
    app.sync.dropUid(r.uid);
    if (r.current) app.store.put(r.uid, r.current, r.current.version);
    else if (op && op.op === "create") app.store.remove(r.uid);
    else app.api.get(`boxes/${r.uid}/`).then((b) => { app.store.put(b.uid, b, b.version); app.refresh(); })
      .catch(() => { app.store.remove(r.uid); app.refresh(); });
    toast(r.detail || "A change was refused by the server.", "error", 8000);
    app.refresh();
  }

  showSaveStatus(s) {
    const el = $("save-status");
    if (!el) return;
    if (this.app.readOnly) { el.textContent = "Read-only"; el.className = "save-status"; return; }
    if (s.pending && s.failures) {
      el.textContent = `${s.error === "offline" ? "Offline" : "Not saved yet"} · ${s.pending} change(s) kept here`;
      el.title = s.error || "";
      el.className = "save-status bad";
    } else if (s.pending || s.running) {
      el.textContent = `Saving ${s.pending || ""}…`;
      el.className = "save-status busy";
    } else {
      el.textContent = "All changes saved";
      el.className = "save-status ok";
    }
  }

  // Read-only (submitted, closed, refused, or open in another tab): the banner says so and why, the
  // controls that change boxes are disabled, the empty list and the hint line stop inviting edits,
  // and every editing key answers with the reason (app.writable).
  setReadOnly(reason) {
    const app = this.app;
    app.readOnly = true;
    app.readOnlyReason = reason;
    const banner = $("banner");
    banner.textContent = "";
    banner.append(Object.assign(document.createElement("b"), { textContent: "Read-only." }), " ", reason);
    banner.hidden = false;
    this.showSaveStatus(app.sync.status());
    document.body.classList.add("read-only");
    for (const id of ["btn-submit", "btn-undo", "btn-redo", "btn-carry-start", "btn-carry-end", "btn-accept-all"]) $(id).disabled = true;
    $("btn-submit").title = reason;
    for (const b of document.querySelectorAll("[data-mode]")) b.disabled = b.dataset.mode !== "select";
    $("object-empty").textContent = "No boxes on this frame. The assignment is read-only: nothing can be added.";
    if (app.mode && app.mode !== "select") app.setMode("select");
    app.refresh();
  }

  // A second tab of the same assignment takes over; this one pauses (one writer at a time).
  watchTabs() {
    if (!("BroadcastChannel" in window)) return;
    const app = this.app;
    this.tabId = newUid();
    this.channel = new BroadcastChannel(`sane-assignment-${app.cfg.assignment}`);
    this.channel.onmessage = (ev) => {
      if (ev.data && ev.data.type === "hello" && ev.data.tab !== this.tabId && !app.readOnly) {
        app.sync.flush().finally(() => { app.sync.paused = true; });
        this.setReadOnly("This assignment is open in another tab; this tab is paused. Reload it to work here.");
      }
    };
    this.channel.postMessage({ type: "hello", tab: this.tabId });
  }
}
