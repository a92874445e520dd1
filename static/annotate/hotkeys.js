// Every action of the tool with its keys: the one table both the key handler and the help overlay use,
// so the help can never miss a key. An action with a `feature` exists only where the assignment's tool
// configuration enables that feature (the server's `features`): the help, the hint line and the key
// handler leave it out elsewhere.

export const HOTKEYS = [
  { group: "Create", keys: ["C"], action: "modeOneClick", feature: "oneclick", text: "One-click mode: click a point of an object to get its box (or hold C and click)" },
  { group: "Create", keys: ["B"], action: "modeDraw", text: "Draw mode: drag a rectangle in the bird's-eye view" },
  { group: "Create", keys: ["V"], action: "modeSelect", text: "Select mode: click a box to select it, drag it in any 2D view" },
  { group: "Create", keys: ["J", "Shift+J"], action: "nextProposal", feature: "proposals", text: "Highlight the next / previous proposal (grey box, nearest first; Z zooms onto it)" },
  { group: "Create", keys: ["Enter"], action: "acceptProposal", feature: "proposals", text: "Accept the highlighted proposal" },
  { group: "Create", keys: ["Shift+P"], action: "acceptAllProposals", feature: "proposals", text: "Accept all proposals shown (those that overlap no box)" },
  { group: "Tracks", keys: ["Shift+N"], action: "nextTrack", feature: "tracks", text: "Go to the next track proposal to check (doubtful first): to a frame where it is, highlighted" },
  { group: "Tracks", keys: ["Shift+Enter"], action: "acceptTrack", feature: "tracks", text: "Accept the highlighted track: its boxes on all its frames (one undo step); edit one and the frames around it follow" },
  { group: "Tracks", keys: ["Shift+X"], action: "rejectTrack", feature: "tracks", text: "Reject the highlighted track: hidden on all its frames (Ctrl+Z brings it back)" },
  { group: "Select", keys: ["Tab", "Shift+Tab"], action: "selectNext", text: "Select the next / previous box" },
  { group: "Select", keys: ["Esc"], action: "escape", text: "Deselect, leave a mode, close a panel" },
  { group: "Select", keys: ["Z"], action: "focus", text: "Zoom the views onto the selected box" },
  { group: "Edit", keys: ["W", "S"], action: "move", text: "Move forward / back along the heading (5 cm)" },
  { group: "Edit", keys: ["A", "D"], action: "move", text: "Move left / right (5 cm)" },
  { group: "Edit", keys: ["R", "F"], action: "move", text: "Move up / down (5 cm)" },
  { group: "Edit", keys: ["Q", "E"], action: "rotate", text: "Rotate left / right (1°)" },
  { group: "Edit", keys: ["Shift+W", "Shift+S"], action: "resize", text: "Longer / shorter" },
  { group: "Edit", keys: ["Shift+D", "Shift+A"], action: "resize", text: "Wider / narrower" },
  { group: "Edit", keys: ["Shift+R", "Shift+F"], action: "resize", text: "Taller / lower" },
  { group: "Edit", keys: ["G"], action: "refit", feature: "oneclick", text: "Re-fit the box to the points it holds (kept only where it fits them better; the message says which)" },
  { group: "Edit", keys: ["H"], action: "height", feature: "oneclick", text: "Estimate the height (bottom on the ground)" },
  { group: "Edit", keys: ["1 … 8"], action: "setClass", text: "Set the class (numbers shown in the sidebar)" },
  { group: "Edit", keys: ["I"], action: "editTrack", text: "Edit the track id" },
  { group: "Edit", keys: ["L"], action: "lock", text: "Lock / unlock (a locked box is final: nothing moves it)" },
  { group: "Edit", keys: ["Delete", "X"], action: "delete", text: "Delete the box" },
  { group: "Track", keys: ["U"], action: "sizeToTrack", text: "Give this box's size to every box of its track (one size per object)" },
  { group: "Track", keys: ["Shift+U"], action: "bestSize", feature: "guided", text: "The track's size from its best-seen frames (most points, nearest), for all its boxes" },
  { group: "Track", keys: ["K"], action: "interpolate", feature: "motion", text: "Interpolate: fill the frames between this keyframe and the track's next / previous keyframe" },
  { group: "Track", keys: ["Shift+K"], action: "confirmInterpolated", feature: "motion", text: "Confirm the track's interpolated (dashed) boxes" },
  { group: "Frames", keys: ["→", "N"], action: "nextFrame", text: "Next frame: every box is carried forward (by the tracker chosen in the settings)" },
  { group: "Frames", keys: ["←"], action: "prevFrame", text: "Previous frame: the boxes missing there are carried backward" },
  { group: "Frames", keys: ["Shift+→"], action: "carryToEnd", text: "Carry this frame's boxes to the end of the task (each until it stops; the sidebar says where and why)" },
  { group: "Frames", keys: ["Shift+←"], action: "carryToStart", text: "Carry this frame's boxes back to the start of the task" },
  { group: "Frames", keys: ["T"], action: "retrack", text: "Carry the previous frame's boxes here again (locked boxes stay)" },
  { group: "History", keys: ["Ctrl+Z"], action: "undo", text: "Undo" },
  { group: "History", keys: ["Ctrl+Shift+Z", "Ctrl+Y"], action: "redo", text: "Redo" },
  { group: "View", keys: ["M"], action: "colorMode", text: "Colour points by height / intensity" },
  { group: "View", keys: ["+", "−"], action: "pointSize", text: "Bigger / smaller points" },
  { group: "View", keys: ["P"], action: "toggleProposals", feature: "proposals", text: "Show / hide proposals" },
  { group: "View", keys: ["Y"], action: "cameraPoints", text: "LiDAR points over the camera image, coloured by depth (frames with an image)" },
  { group: "View", keys: ["Shift+I"], action: "cameraPanel", text: "Hide / show the camera image (frames with an image; a click on it boxes the object there)" },
  { group: "View", keys: ["O"], action: "settings", text: "Settings (point size, colours, and the options of the tools this task has)" },
  { group: "View", keys: ["?"], action: "help", text: "This help" },
  { group: "Finish", keys: ["Ctrl+Enter"], action: "submit", text: "Submit (every frame must have been visited; frames left empty between frames with boxes are named first)" },
];

// The table's entries the enabled features allow (a Set of feature names).
export function enabledHotkeys(features) {
  return HOTKEYS.filter((h) => !h.feature || features.has(h.feature));
}

// The feature an action needs, or null.
export function featureOf(action) {
  const h = HOTKEYS.find((k) => k.action === action && k.feature);
  return h ? h.feature : null;
}

// key event -> [action, argument]
export function actionFor(ev) {
  const k = ev.key;
  const ctrl = ev.ctrlKey || ev.metaKey;
  const lower = k.length === 1 ? k.toLowerCase() : k;
  if (ctrl) {
    if (lower === "z") return ev.shiftKey ? ["redo"] : ["undo"];
    if (lower === "y") return ["redo"];
    if (k === "Enter") return ["submit"];
    return null;
  }
  if (ev.altKey) return null;
  if (k === "?") return ["help"];
  if (k === "Escape") return ["escape"];
  if (k === "Enter") return [ev.shiftKey ? "acceptTrack" : "acceptProposal"];
  if (k === "Tab") return ["selectNext", ev.shiftKey ? -1 : 1];
  if (k === "ArrowRight") return [ev.shiftKey ? "carryToEnd" : "nextFrame"];
  if (k === "ArrowLeft") return [ev.shiftKey ? "carryToStart" : "prevFrame"];
  if (k === "Delete" || k === "Backspace") return ["delete"];
  if (k === "+" || k === "=") return ["pointSize", 1];
  if (k === "-" || k === "_") return ["pointSize", -1];
  if (/^[1-9]$/.test(k)) return ["setClass", Number(k) - 1];
  const shift = ev.shiftKey;
  const moves = { w: [1, 0, 0], s: [-1, 0, 0], a: [0, 1, 0], d: [0, -1, 0], r: [0, 0, 1], f: [0, 0, -1] };
  if (lower in moves) {
    if (shift) {
      const grow = { w: [1, 0, 0], s: [-1, 0, 0], d: [0, 1, 0], a: [0, -1, 0], r: [0, 0, 1], f: [0, 0, -1] };
      return ["resize", grow[lower]];
    }
    return ["move", moves[lower]];
  }
  if (lower === "q") return ["rotate", 1];
  if (lower === "e") return ["rotate", -1];
  if (lower === "p") return shift ? ["acceptAllProposals"] : ["toggleProposals"];
  if (lower === "j") return ["nextProposal", shift ? -1 : 1];
  if (lower === "u") return [shift ? "bestSize" : "sizeToTrack"];
  if (lower === "k") return [shift ? "confirmInterpolated" : "interpolate"];
  if (lower === "i") return [shift ? "cameraPanel" : "editTrack"];
  if (lower === "y") return ["cameraPoints"];
  if (shift && lower === "n") return ["nextTrack"];
  if (shift && lower === "x") return ["rejectTrack"];
  const simple = { c: "modeOneClick", b: "modeDraw", v: "modeSelect", z: "focus", g: "refit", h: "height",
                   l: "lock", x: "delete", n: "nextFrame", t: "retrack", m: "colorMode", o: "settings" };
  if (lower in simple) return [simple[lower]];
  return null;
}

// A short line of the keys that matter right now, always on screen (only enabled actions); it wraps
// to a second line where the views are narrow, and the help (?) lists every key.
// join: the track a one-click joins now ("Car #3"), or null. proposals: {shown, highlighted}.
// readOnly: nothing can change, so only the keys that look. tracks: {open (track proposals left to
// check), highlighted}.
export function hintLine(mode, hasSelection, features, join = null, proposals = { shown: 0, highlighted: false }, readOnly = false,
                         tracks = { open: 0, highlighted: false }) {
  if (readOnly) return ["Read-only: look, do not change", "click a box to select", "Z zoom", "→/← frame", "? all keys"].join(" · ");
  const oneclick = features.has("oneclick");
  const parts = [];
  if (mode === "oneclick") parts.push(`Click an object's points → box${join ? ` (joins ${join})` : ""}`, "Esc leave");
  else if (mode === "draw") parts.push("Drag a rectangle in the bird's-eye view", "Esc leave");
  else if (tracks.highlighted && features.has("tracks")) {
    parts.push("Shift+Enter accept the track (all its frames)", "Shift+X reject it", "Shift+N next track", "Esc clear");
  } else if (proposals.highlighted) parts.push("Enter accept the proposal", "J / Shift+J next / previous", "Esc clear");
  else {
    if (oneclick) parts.push(`C one-click${join ? ` (joins ${join})` : ""}`);
    parts.push("B draw");
    if (!hasSelection && features.has("tracks") && tracks.open) parts.push(`Shift+N next track to check (${tracks.open})`);
    if (!hasSelection && features.has("proposals") && proposals.shown) parts.push("J proposals (Enter accept, Shift+P all)");
    if (!hasSelection) parts.push("click a box to select");
  }
  if (hasSelection) {
    parts.push("W/A/S/D move", "Q/E rotate", "Shift+W/A/S/D size");
    if (oneclick) parts.push("G re-fit");
    parts.push("L lock", "Del delete", "U size to track");
    if (features.has("motion")) parts.push("K interpolate");
  }
  parts.push("→/← frame", "Shift+→/← carry to end/start", "Ctrl+Z undo", "? all keys");
  return parts.join(" · ");
}
