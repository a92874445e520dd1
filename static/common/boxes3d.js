// Boxes in three.js for both tools: one unit cube's edges, fill and heading mark, shared by every box
// and placed by position, yaw and scale (a box is [x, y, z, l, w, h, yaw], geometric centre).

import * as THREE from "three";

export const UNIT_EDGES = new THREE.EdgesGeometry(new THREE.BoxGeometry(1, 1, 1));
export const UNIT_FILL = new THREE.BoxGeometry(1, 1, 1);
export const HEADING = new THREE.BufferGeometry().setAttribute("position", new THREE.Float32BufferAttribute([
  0, 0, 0, 0.5, 0, 0, // centre to the front face
  0.5, -0.5, -0.5, 0.5, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5, -0.5, 0.5, // a cross on the front face
], 3));

// Puts a unit-sized object where the box is; returns the object.
export function placeBox(object, box) {
  object.position.set(box[0], box[1], box[2]);
  object.rotation.set(0, 0, box[6]);
  object.scale.set(box[3], box[4], box[5]);
  return object;
}

// The box's twelve edges in one material.
export function boxEdges(box, material) {
  return placeBox(new THREE.LineSegments(UNIT_EDGES, material), box);
}
