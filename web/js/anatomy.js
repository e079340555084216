// Patient orientation: a dataset's `orientation` {space: "LPS", axes, origin} gives axes[n], the LPS direction
// (+x the patient's left, +y posterior, +z superior) in which index n grows. World = index × spacing, so the
// patient direction p is the model direction m with m[n] = axes[n] · p.
import { dot, normalize } from './vec3.js';

export const PATIENT = { L: [1, 0, 0], R: [-1, 0, 0], P: [0, 1, 0], A: [0, -1, 0], S: [0, 0, 1], I: [0, 0, -1] };

/** The views of buttons and keys 1–6: the eye on side `from`, `up` up on screen. Side views: superior up; from
 *  above or below: anterior up, as axial slices are read (inferior: the patient's left on screen right). */
export const ANATOMICAL_VIEWS = [
  { name: 'anterior', label: 'Anterior', from: 'A', up: 'S', title: 'View from the front (face)' },
  { name: 'posterior', label: 'Posterior', from: 'P', up: 'S', title: 'View from behind' },
  { name: 'left', label: 'Left', from: 'L', up: 'S', title: "View from the patient's left side" },
  { name: 'right', label: 'Right', from: 'R', up: 'S', title: "View from the patient's right side" },
  { name: 'superior', label: 'Superior', from: 'S', up: 'A', title: 'View from above, anterior up' },
  { name: 'inferior', label: 'Inferior', from: 'I', up: 'A', title: 'View from below, anterior up (as axial slices are read)' },
];

/** The orientation with unit axes if usable (LPS, three finite orthogonal axes), else null (shown as none). */
export function validOrientation(orientation) {
  if (!orientation || (orientation.space && orientation.space !== 'LPS')) return null;
  const axes = orientation.axes;
  if (!Array.isArray(axes) || axes.length !== 3) return null;
  if (!axes.every((a) => Array.isArray(a) && a.length === 3 && a.every(Number.isFinite))) return null;
  const n = axes.map(normalize);
  if (n.some((a) => Math.abs(dot(a, a) - 1) > 1e-6)) return null;
  if (Math.abs(dot(n[0], n[1])) > 1e-3 || Math.abs(dot(n[0], n[2])) > 1e-3 || Math.abs(dot(n[1], n[2])) > 1e-3) return null;
  return { ...orientation, axes: n };
}

/** The model direction of the patient direction p (an LPS vector or a letter). */
export function patientToModel(orientation, p) {
  const v = typeof p === 'string' ? PATIENT[p] : p;
  return normalize(orientation.axes.map((a) => dot(a, v)));
}

export const superiorAxis = (orientation) => patientToModel(orientation, 'S');

/** {direction (centre to eye), up} in model space of the named view. */
export function anatomicalDirection(orientation, name) {
  const v = ANATOMICAL_VIEWS.find((x) => x.name === name);
  if (!v) return null;
  return { direction: patientToModel(orientation, v.from), up: patientToModel(orientation, v.up) };
}

/** The six labels for basis = cameraBasis(camera): {letter, x, y (on screen, y up), toward (the viewer)}. */
export function triadLabels(orientation, basis) {
  return Object.keys(PATIENT).map((letter) => {
    const m = patientToModel(orientation, letter);
    return { letter, x: dot(m, basis.right), y: dot(m, basis.up), toward: -dot(m, basis.forward) };
  });
}
