// The sidebar: the frame's objects (click selects, double-click zooms onto it) and the selected
// box's panel (class, track id, size, the points inside it, and its buttons).

import { cssColor } from "./colors.js";
import { $, toast } from "./ui.js";

export class Sidebar {
  constructor(app) { this.app = app; }

  // The class list of the ontology, numbered for the 1 … 9 keys.
  build() {
    const sel = $("sel-class");
    sel.textContent = "";
    this.app.ontology.forEach((name, i) => {
      const o = document.createElement("option");
      o.value = name;
      o.textContent = i < 9 ? `${i + 1} · ${name}` : name;
      sel.appendChild(o);
    });
  }

  bind() {
    const app = this.app;
    $("sel-class").onchange = (e) => {
      const s = app.selected();
      if (s) {
        app.lastClass = e.target.value;
        if (app.edit(s.uid, { class_name: e.target.value }, `class ${e.target.value}`)) app.action("class", s.uid, { class_name: e.target.value });
      }
      e.target.blur();
    };
    $("sel-track").onchange = (e) => {
      const s = app.selected();
      const v = Number(e.target.value);
      if (!s || !Number.isInteger(v) || v < 0) return;
      const other = app.store.byTrack(app.frame, v);
      if (other && other.uid !== s.uid) { toast(`Track ${v} already has a box on this frame.`, "error"); e.target.value = s.track_id; return; }
      if (app.edit(s.uid, { track_id: v }, `track id ${v}`)) app.action("key", s.uid, { op: "track_id" });
    };
  }

  render(boxes, sel, insideCount) {
    this.renderList(boxes, sel);
    const panel = $("selected-panel");
    panel.hidden = !sel;
    if (sel) this.renderSelected(sel, insideCount);
  }

  renderList(boxes, sel) {
    const app = this.app;
    const list = $("object-list");
    list.textContent = "";
    for (const b of boxes) {
      const li = document.createElement("li");
      li.classList.toggle("selected", !!sel && b.uid === sel.uid);
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = cssColor(b.class_name);
      const name = document.createElement("span");
      name.textContent = `${b.class_name} #${b.track_id}`;
      const meta = document.createElement("span");
      meta.className = "meta";
      meta.textContent = `${b.locked ? "locked · " : ""}${b.interpolated ? "interpolated · " : ""}${b.source.replace("_", "-")}`;
      li.classList.toggle("interpolated", !!b.interpolated);
      li.append(sw, name, meta);
      li.onclick = () => app.select(b.uid);
      li.ondblclick = () => app.viewer.focus(b.box);
      list.appendChild(li);
    }
    $("object-count").textContent = boxes.length ? `(${boxes.length})` : "";
    $("object-empty").hidden = boxes.length > 0;
  }

  renderSelected(sel, insideCount) {
    $("sel-class").value = sel.class_name;
    if (document.activeElement !== $("sel-track")) $("sel-track").value = sel.track_id;
    const b = sel.box;
    const dims = $("sel-dims");
    dims.textContent = "";
    const lines = [`x ${b[0].toFixed(2)}  y ${b[1].toFixed(2)}  z ${b[2].toFixed(2)} m`,
                   `l ${b[3].toFixed(2)}  w ${b[4].toFixed(2)}  h ${b[5].toFixed(2)} m`,
                   `heading ${(b[6] * 180 / Math.PI).toFixed(1)}°`];
    for (const t of lines) { const d = document.createElement("div"); d.textContent = t; dims.appendChild(d); }
    const pts = document.createElement("div");
    pts.className = "pts";
    pts.textContent = `${insideCount} points inside (pink)`;
    dims.appendChild(pts);
    this.renderTrack(sel);
    $("btn-lock").textContent = sel.locked ? "Unlock " : "Lock ";
    $("btn-lock").appendChild(Object.assign(document.createElement("kbd"), { textContent: "L" }));
    for (const id of ["btn-refit", "btn-height", "btn-delete", "sel-class", "sel-track"]) $(id).disabled = sel.locked || this.app.readOnly;
    for (const id of ["btn-size-track", "btn-best-size", "btn-interpolate", "btn-confirm", "btn-lock"]) $(id).disabled = this.app.readOnly;
  }

  // The selected box's track: its frames, and which of them are interpolated (dashed, to be checked).
  renderTrack(sel) {
    const boxes = this.app.tracks.trackBoxes(sel.track_id);
    const interp = boxes.filter((b) => b.interpolated).map((b) => b.frame);
    const el = $("sel-track-info");
    el.textContent = `Track #${sel.track_id}: ${boxes.length} frame(s)`
      + (boxes.length ? ` (${boxes[0].frame}–${boxes[boxes.length - 1].frame})` : "");
    const line = $("sel-interpolated");
    line.hidden = !interp.length;
    line.textContent = interp.length ? `Interpolated on frame(s) ${interp.join(", ")}${sel.interpolated ? " (this one too)" : ""}: `
      + "check them, then Shift+K confirms" : "";
  }
}
