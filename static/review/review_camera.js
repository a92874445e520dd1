// The camera image of the reviewed frame (frames with an image only), under the 3D view: the workers'
// boxes in their colours, the consensus (white, green once accepted, grey outside the result, the
// selected one thicker), the reference on gold frames (red, dashed) and the reviewer's unsaved fix,
// as the bird's-eye view colours them; the LiDAR points over it on request. With several cameras, the
// one that sees the selected box best (the selector picks another). Loaded after the points.

import { bestCamera, CameraPanel, ImageCache } from "../common/camera.js";

const EDIT_COLOUR = "#ffb020";

// api: the page's client; getState() -> the page's state; show(id): whether a legend box is ticked.
export function mountCamera(api, getState, show) {
  const root = document.getElementById("review-camera");
  const { data, points } = getState();
  const cams = (data && data.images) || [];
  if (!root || !cams.length) return { draw() {} };
  const canvas = document.getElementById("review-camera-canvas");
  const select = document.getElementById("review-camera-select");
  const panel = new CameraPanel(canvas);
  const cache = new ImageCache(api, 4);
  let name = cams[0].camera, selected, loaded = null;
  for (const c of cams) select.appendChild(Object.assign(document.createElement("option"), { value: c.camera, textContent: c.camera }));
  select.hidden = cams.length < 2;
  select.onchange = () => { name = select.value; draw(); };
  document.getElementById("show-camera-points")?.addEventListener("change", (e) => { panel.showPoints(e.target.checked); draw(); });
  root.hidden = false;
  panel.setPoints(points ? points.positions : null);

  function boxes() {
    const s = getState(), out = [];
    if (show("show-reference")) for (const r of s.data.reference) out.push({ box: r.box, color: "#ff4040", dashed: true, kind: "reference" });
    if (show("show-workers")) for (const w of s.data.workers) for (const b of w.boxes) out.push({ box: b.box, color: w.colour, width: 1, kind: `worker:${w.key}` });
    if (show("show-consensus")) {
      for (const c of s.data.consensus) {
        const colour = c.accepted ? "#59e07a" : c.in_result ? "#ffffff" : "#8a8f96";
        out.push({ box: c.box, color: colour, width: c.id === s.selected ? 3.5 : 2, dashed: !!(s.edit && s.edit.id === c.id), kind: "consensus" });
      }
    }
    if (s.edit) out.push({ box: s.edit.box, color: EDIT_COLOUR, width: 2.5, kind: "edit" });
    return out;
  }

  function draw() {
    const s = getState();
    const sel = s.data.consensus.find((c) => c.id === s.selected);
    if (s.selected !== selected) { // a new selection: the camera that sees it best
      selected = s.selected;
      if (sel) name = bestCamera(cams, sel.box).camera;
    }
    const cam = cams.find((c) => c.camera === name) || cams[0];
    select.value = cam.camera;
    canvas.style.aspectRatio = `${cam.width} / ${cam.height}`;
    panel.setCamera(cam);
    panel.setBoxes(boxes());
    const key = `${cam.camera}|${panel.neededWidth()}`;
    if (loaded !== key) {
      loaded = key;
      cache.get(cam.camera, cam.url, panel.neededWidth()).then((bitmap) => {
        if (panel.camera !== cam) return;
        panel.setImage(bitmap);
        root.dataset.imageWidth = bitmap.width;
        draw();
      }).catch((err) => { panel.setImage(null, `No image: ${err.message}`); panel.draw(); });
    }
    panel.draw();
    root.dataset.camera = cam.camera;
    root.dataset.drawnBoxes = panel.drawnBoxes;
  }

  draw();
  return { draw, panel };
}
