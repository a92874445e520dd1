// Submitting (Ctrl+Enter): every frame visited and every change saved first; then what the crowd
// side answers (workers.actions.submission): a completion code to show, a marketplace to post to
// (MTurk's externalSubmit) or a page to continue to.

import { ApiError, NetworkError } from "../common/api.js";
import { $, closeOverlays, openOverlay } from "./ui.js";

export class SubmitFlow {
  constructor(app) {
    this.app = app;
    this.result = null; // the server's answer once submitted
  }

  bind() {
    $("submit-confirm").onclick = () => this.confirm();
  }

  open() {
    const app = this.app, frames = app.info.frames.length;
    const missing = app.frames.unvisited();
    const n = app.store.allLive().length;
    const interp = app.store.allLive().filter((b) => b.interpolated).length;
    $("submit-summary").textContent = `${n} box(es) on ${frames} frame(s). Frames visited: ${frames - missing.length} of ${frames}.`
      + (interp ? ` ${interp} interpolated box(es) are not checked yet (dashed): check them, or confirm them with Shift+K.` : "");
    const problem = $("submit-problem");
    problem.hidden = !missing.length;
    problem.textContent = missing.length ? `Visit frame(s) ${missing.join(", ")} first (click them in the sidebar).` : "";
    $("submit-confirm").disabled = !!missing.length || app.readOnly;
    openOverlay("submit");
  }

  async confirm() {
    const app = this.app;
    const problem = $("submit-problem");
    const say = (text) => { problem.textContent = text; problem.hidden = false; };
    $("submit-confirm").disabled = true;
    await app.sync.flush();
    if (app.sync.pending() || app.sync.events.length) {
      say(`${app.sync.pending()} change(s) are not saved yet (offline?). Submit again when the status says "All changes saved".`);
      $("submit-confirm").disabled = false;
      return;
    }
    let res;
    try {
      res = await app.api.post("submit/");
    } catch (err) {
      say(err instanceof NetworkError ? "Offline: try again when the network is back." : err.message);
      $("submit-confirm").disabled = err instanceof ApiError && err.status !== 409 ? false : !!(err instanceof ApiError);
      return;
    }
    closeOverlays();
    this.result = res;
    app.history.clear();
    app.session.setReadOnly("Submitted: thank you! The boxes are read-only now.");
    this.showDone(res);
  }

  showDone(res) {
    const crowd = res.crowd || {};
    $("done-detail").textContent = crowd.message || `${res.boxes} box(es) submitted.`;
    if (crowd.completion_code) {
      $("done-code").textContent = `Completion code: ${crowd.completion_code}`;
      $("done-code").hidden = false;
    }
    if (crowd.post_to) {
      const form = document.createElement("form");
      form.method = "POST";
      form.action = crowd.post_to;
      for (const [k, v] of Object.entries(crowd.fields || {})) {
        const input = document.createElement("input");
        input.type = "hidden"; input.name = k; input.value = v;
        form.appendChild(input);
      }
      document.body.appendChild(form);
      form.submit();
      return;
    }
    const next = crowd.redirect_url || crowd.next_url;
    if (next) { $("done-continue").href = next; $("done-continue").hidden = false; }
    $("done-close").classList.toggle("primary", !next); // the dialog's one way on takes the focus
    openOverlay("done");
  }
}
