// The settings panel (O): one-click radius, tracker, point size and colours, proposals. A change
// shows at once and is kept on the server for this annotator (retried while offline). The tracker
// list offers only the trackers the tool configuration allows; the one-click and proposal settings
// show only with their features (data-feature in the page).

import { ApiError } from "../common/api.js";
import { $, toast } from "./ui.js";

export class SettingsPanel {
  constructor(app) {
    this.app = app;
    this.unsaved = null; // changes not stored on the server yet
  }

  // Shows app.settings in the views and the panel.
  apply() {
    const app = this.app, s = app.settings;
    app.viewer.setPointSize(s.point_size);
    app.viewer.setColorMode(s.color_mode);
    $("set-radius").value = s.oneclick_radius; $("out-radius").textContent = s.oneclick_radius.toFixed(2);
    $("set-size").value = s.point_size; $("out-size").textContent = s.point_size;
    $("set-color").value = s.color_mode;
    $("set-proposals").checked = s.show_proposals;
    $("set-unlikely").checked = !!s.show_unlikely_proposals;
    $("set-unlikely").disabled = !(app.info.proposal_min_score > 0); // nothing is hidden otherwise
    for (const o of [...$("set-tracker").options]) if (!app.trackers.includes(o.value)) o.remove(); // only allowed trackers
    $("set-tracker").value = s.tracker;
    $("set-tracker").disabled = app.trackers.length < 2;
  }

  async change(changes) {
    const app = this.app;
    Object.assign(app.settings, changes);
    this.apply();
    app.proposals.render();
    this.unsaved = { ...(this.unsaved || {}), ...changes };
    try {
      await app.api.patch("settings/", this.unsaved);
      this.unsaved = null;
    } catch (err) {
      if (err instanceof ApiError) { toast(err.message, "error"); this.unsaved = null; }
      else setTimeout(() => { if (this.unsaved) this.change({}); }, 10000);
    }
  }

  bind() {
    $("set-radius").oninput = (e) => { $("out-radius").textContent = Number(e.target.value).toFixed(2); };
    $("set-radius").onchange = (e) => this.change({ oneclick_radius: Number(e.target.value) });
    $("set-tracker").onchange = (e) => this.change({ tracker: e.target.value });
    $("set-size").oninput = (e) => this.change({ point_size: Number(e.target.value) });
    $("set-color").onchange = (e) => this.change({ color_mode: e.target.value });
    $("set-proposals").onchange = (e) => this.change({ show_proposals: e.target.checked });
    $("set-unlikely").onchange = (e) => this.change({ show_unlikely_proposals: e.target.checked });
  }
}
