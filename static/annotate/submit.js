// Submitting (Ctrl+Enter): every frame visited and every change saved first; frames left empty
// between frames with boxes are named (an object missed in the middle of its track?), with a way
// to each and "Submit anyway"; then what the crowd side answers (workers.actions.submission): a
// completion code to show, a marketplace to post to (MTurk's externalSubmit) or a page to continue to.

import { ApiError, NetworkError } from "../common/api.js";
import { $, closeOverlays, openOverlay, toast } from "./ui.js";

const GOTO_SHOWN = 8; // frames of the warning with a button of their own

// The task's frames with no box that lie between two frames with boxes (the frames before the first
// boxed frame and after the last are not: the objects may not have come yet, or have gone).
export function emptyBetween(frameIndices, boxedFrames) {
  const boxed = frameIndices.filter((i) => boxedFrames.has(i));
  if (boxed.length < 2) return [];
  const first = boxed[0], last = boxed[boxed.length - 1];
  return frameIndices.filter((i) => i > first && i < last && !boxedFrames.has(i));
}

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
    if (app.readOnly) { toast(app.readOnlyReason || "Read-only: nothing to submit."); return; }
    const missing = app.frames.unvisited();
    const live = app.store.allLive();
    const interp = live.filter((b) => b.interpolated).length;
    $("submit-summary").textContent = `${live.length} box(es) on ${frames} frame(s). Frames visited: ${frames - missing.length} of ${frames}.`
      + (interp ? ` ${interp} interpolated box(es) are not checked yet (dashed): check them, or confirm them with Shift+K.` : "");
    const problem = $("submit-problem");
    problem.hidden = !missing.length;
    problem.textContent = missing.length ? `Visit frame(s) ${missing.join(", ")} first (click them in the sidebar).` : "";
    const empty = emptyBetween(app.info.frames.map((f) => f.index), new Set(live.map((b) => b.frame)));
    this.showEmptyWarning(empty);
    const confirm = $("submit-confirm");
    confirm.disabled = !!missing.length;
    confirm.textContent = empty.length ? "Submit anyway" : "Submit";
    confirm.classList.toggle("primary", !empty.length); // with a warning, the way to the first empty frame takes the focus
    openOverlay("submit");
  }

  // The warning about frames left empty between frames with boxes, with a button to each of them.
  showEmptyWarning(empty) {
    const el = $("submit-warning");
    el.hidden = !empty.length;
    el.textContent = "";
    if (!empty.length) return;
    const text = empty.length === 1 ? `Frame ${empty[0]} has no boxes, but frames before and after it do`
      : `Frames ${empty.join(", ")} have no boxes, but frames before and after them do`;
    el.append(`${text}: an object missed there? Go to ${empty.length === 1 ? "it" : "them"} and check, or submit anyway.`,
              document.createElement("br"));
    empty.slice(0, GOTO_SHOWN).forEach((index, k) => {
      const b = document.createElement("button");
      b.className = `goto${k === 0 ? " primary" : ""}`;
      b.dataset.frame = index;
      b.textContent = `Go to frame ${index}`;
      b.onclick = () => { closeOverlays({ restore: false }); this.app.frames.goto(index); };
      el.appendChild(b);
    });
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
