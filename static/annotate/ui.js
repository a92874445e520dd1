// The page around the views: the busy line, toasts, the overlays (help, settings, submit, done) and
// the help's list of keys, built from the hotkey table (hotkeys.js) so it can never miss a key (and
// lists only what the tool configuration enables).

import { enabledHotkeys } from "./hotkeys.js";

export const $ = (id) => document.getElementById(id);

const OVERLAYS = ["help", "settings", "submit", "done"];

export function busy(text) {
  const el = $("busy");
  el.hidden = !text;
  if (text) el.textContent = text;
}

export function toast(text, kind = "", ms = 3500) {
  const el = document.createElement("div");
  el.className = `toast ${kind}`;
  el.textContent = text;
  $("toasts").appendChild(el);
  while ($("toasts").children.length > 4) $("toasts").firstChild.remove();
  setTimeout(() => el.remove(), ms);
}

export function openOverlay(id) {
  closeOverlays();
  $(id).hidden = false;
}

export function closeOverlays() {
  for (const id of OVERLAYS) $(id).hidden = true;
}

// An overlay that takes the keys (the done overlay does not: the tool is read-only then).
export function keyOverlayOpen() {
  return !$("help").hidden || !$("settings").hidden || !$("submit").hidden;
}

// The help: the keys of the actions the assignment's features enable (a Set of feature names).
export function openHelp(features) {
  const groups = new Map();
  for (const h of enabledHotkeys(features)) {
    if (!groups.has(h.group)) groups.set(h.group, []);
    groups.get(h.group).push(h);
  }
  const keys = $("help-keys");
  keys.textContent = "";
  for (const [group, items] of groups) {
    const h3 = document.createElement("h3");
    h3.textContent = group;
    keys.appendChild(h3);
    for (const h of items) {
      const row = document.createElement("div");
      const k = document.createElement("span");
      k.className = "k";
      for (const key of h.keys) {
        const kbd = document.createElement("kbd");
        kbd.textContent = key;
        k.append(kbd, " ");
      }
      const t = document.createElement("span");
      t.textContent = h.text;
      row.append(k, t);
      keys.appendChild(row);
    }
  }
  openOverlay("help");
}

// Close buttons, and a click on the backdrop around a panel.
export function bindOverlays() {
  for (const id of ["help-close", "settings-close", "submit-cancel", "done-close"]) $(id).onclick = () => closeOverlays();
  for (const id of ["help", "settings", "submit"]) $(id).addEventListener("click", (e) => { if (e.target.id === id) closeOverlays(); });
}
