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

// One toast at a time, at the foot of the 3D view (never over the side and front views): a new one
// replaces the one shown (so a run of "Proposal n of 7" updates in place) and each times out.
let toastTimer = null;

export function toast(text, kind = "", ms = 3500) {
  const box = $("toasts");
  let el = box.querySelector(".toast");
  if (!el) { el = document.createElement("div"); box.appendChild(el); }
  el.className = `toast ${kind}`;
  el.textContent = text;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => el.remove(), ms);
}

// The overlays are modal dialogs: opening one puts the focus on its primary button (the first
// control when that is disabled), makes the page behind inert (no clicks, no focus), and keeps the
// keys to itself (dialogKey: Tab cycles its controls, Esc closes it; no hotkey reaches the tool).
// Closing it gives the focus back to where it was (the button that opened it, say).
const FOCUSABLE = "button, [href], input, select, textarea, [tabindex]:not([tabindex='-1'])";
let returnFocus = null;

export function openOverlay(id) {
  const back = openOverlayId() ? returnFocus : document.activeElement;
  closeOverlays({ restore: false });
  returnFocus = back;
  $(id).hidden = false;
  setBehindInert(true);
  (primaryControl($(id)) || $(id).querySelector(".panel")).focus();
}

export function closeOverlays({ restore = true } = {}) {
  const was = openOverlayId();
  for (const id of OVERLAYS) $(id).hidden = true;
  setBehindInert(false);
  if (!was || !restore) return;
  const el = returnFocus;
  returnFocus = null;
  if (el && el.isConnected && el !== document.body && typeof el.focus === "function") el.focus();
  else if (document.activeElement && document.activeElement.blur) document.activeElement.blur();
}

// The open overlay's id, or null.
export function openOverlayId() {
  return OVERLAYS.find((id) => !$(id).hidden) || null;
}

// Whether a dialog is open: then the keys are its own, none reaches the tool.
export function keyOverlayOpen() {
  return openOverlayId() !== null;
}

function setBehindInert(on) {
  for (const el of [document.querySelector(".topbar"), $("tool")]) if (el) el.inert = on;
}

function controls(overlay) {
  return [...overlay.querySelectorAll(FOCUSABLE)].filter((el) => !el.disabled && !el.closest("[hidden]") && el.getClientRects().length > 0);
}

function primaryControl(overlay) {
  const list = controls(overlay);
  return list.find((el) => el.classList.contains("primary")) || list[0] || null;
}

// A key while a dialog is open: Esc closes it, Tab / Shift+Tab cycle its controls (the focus never
// leaves it); any other key goes to the focused control only. False when no dialog is open.
export function dialogKey(e) {
  const id = openOverlayId();
  if (!id) return false;
  if (e.key === "Escape") { e.preventDefault(); closeOverlays(); return true; }
  if (e.key === "Tab") {
    e.preventDefault();
    const list = controls($(id));
    if (!list.length) return true;
    const i = list.indexOf(document.activeElement);
    const next = i < 0 ? (e.shiftKey ? list.length - 1 : 0) : (i + (e.shiftKey ? -1 : 1) + list.length) % list.length;
    list[next].focus();
  }
  return true;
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
