// The class / track labels over the boxes in the 3D view: one element a box, placed after each render.

import * as THREE from "three";

import { cssColor } from "./colors.js";

export class BoxLabels {
  constructor(parent) {
    this.layer = document.createElement("div");
    this.layer.className = "labels";
    parent.appendChild(this.layer);
    this.els = new Map(); // uid -> element
  }

  sync(boxes, selectedUid) {
    const keep = new Set();
    for (const b of boxes) {
      keep.add(b.uid);
      let el = this.els.get(b.uid);
      if (!el) {
        el = document.createElement("span");
        el.className = "box-label";
        this.layer.appendChild(el);
        this.els.set(b.uid, el);
      }
      // a box of the worker: class, track, state; anything else (a track proposal) brings its own label and colour
      el.textContent = b.label || `${b.class_name} #${b.track_id}${b.locked ? " · locked" : ""}${b.interpolated ? " · interpolated" : ""}`;
      el.classList.toggle("interpolated", !!b.interpolated);
      el.style.borderColor = b.color !== undefined ? `#${b.color.toString(16).padStart(6, "0")}` : cssColor(b.class_name);
      el.classList.toggle("selected", b.uid === selectedUid);
      el.dataset.box = JSON.stringify(b.box);
    }
    for (const [uid, el] of this.els) if (!keep.has(uid)) { el.remove(); this.els.delete(uid); }
  }

  // Over the top of each box as the camera sees it; hidden when off the view.
  place(camera, rect) {
    const v = new THREE.Vector3();
    for (const el of this.els.values()) {
      const b = JSON.parse(el.dataset.box);
      v.set(b[0], b[1], b[2] + b[5] / 2 + 0.3).project(camera);
      const visible = v.z < 1 && Math.abs(v.x) <= 1 && Math.abs(v.y) <= 1;
      el.style.display = visible ? "" : "none";
      if (visible) {
        el.style.left = `${((v.x + 1) / 2) * rect.width}px`;
        el.style.top = `${((1 - v.y) / 2) * rect.height}px`;
      }
    }
  }
}
