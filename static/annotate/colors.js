// Colours of the annotation tool: one per class (boxes, labels, the object list), and the point
// colours by height or intensity, with pink kept for the points inside the selected box.

export const CLASS_COLORS = {
  Car: 0x4fb3ff, Van: 0x3fd68f, Truck: 0xf2cc60, Pedestrian: 0xff7b72, Person_sitting: 0xffa657,
  Cyclist: 0xd2a8ff, Tram: 0x56d4dd, Misc: 0xa0a8b4,
};
const EXTRA_COLORS = [0xf778ba, 0x9be9a8, 0xffdf5d, 0x79c0ff];
export function classColor(name) {
  if (name in CLASS_COLORS) return CLASS_COLORS[name];
  let h = 0;
  for (const ch of String(name)) h = (h * 31 + ch.charCodeAt(0)) >>> 0;
  return EXTRA_COLORS[h % EXTRA_COLORS.length];
}

export function cssColor(name) { return "#" + classColor(name).toString(16).padStart(6, "0"); }

export const HIGHLIGHT = [255, 64, 160]; // points inside the selected box

// Heights: dark blue (ground) through cyan, green, yellow to orange (tree tops); no pink in it,
// so the selected box's pink points stand out.
const STOPS = [[0, 35, 60, 130], [0.25, 30, 140, 200], [0.5, 60, 200, 120], [0.75, 230, 210, 60], [1, 255, 130, 40]];
function ramp(t) {
  t = Math.min(1, Math.max(0, t));
  for (let k = 1; k < STOPS.length; k++) {
    if (t <= STOPS[k][0]) {
      const [t0, r0, g0, b0] = STOPS[k - 1], [t1, r1, g1, b1] = STOPS[k];
      const u = (t - t0) / (t1 - t0);
      return [r0 + u * (r1 - r0), g0 + u * (g1 - g0), b0 + u * (b1 - b0)];
    }
  }
  return STOPS[STOPS.length - 1].slice(1);
}

// Fills out (Uint8Array, 3 a point) with the colours of the decoded frame's points.
export function pointColors(decoded, mode, out) {
  const { count, positions, intensity } = decoded;
  if (mode === "intensity") {
    for (let i = 0; i < count; i++) {
      const t = Math.min(1, intensity[i] / 160);
      out[3 * i] = 60 + 195 * t; out[3 * i + 1] = 70 + 170 * t; out[3 * i + 2] = 90 + 60 * t;
    }
  } else {
    for (let i = 0; i < count; i++) {
      const [r, g, b] = ramp((positions[3 * i + 2] + 2.0) / 4.0);
      out[3 * i] = r; out[3 * i + 1] = g; out[3 * i + 2] = b;
    }
  }
  return out;
}
