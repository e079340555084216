// The camera model: eye/target/up/fovy in world units (CONVENTIONS §4) and the moves the inputs ask for.
// Pure functions returning new cameras, so the URL state and the tests can rebuild any view exactly.
import { add, sub, scale, dot, cross, length, normalize, rotate } from './vec3.js';
import { anatomicalDirection } from './anatomy.js';

const Z_UP = [0, 0, 1];

/** The right and true-up axes of the camera's frame, as the renderer builds them. */
export function cameraBasis(camera) {
  const forward = normalize(sub(camera.target, camera.eye));
  const right = normalize(cross(forward, camera.up));
  const up = cross(right, forward);
  return { forward, right, up };
}

/** Distance at which a sphere of this radius fills the narrower side of the view, with a small margin. */
function framingDistance(radius, fovyDeg, aspect) {
  const halfV = (fovyDeg * Math.PI) / 360;
  const halfH = Math.atan(Math.tan(halfV) * Math.max(aspect, 1e-3));
  return (1.08 * radius) / Math.sin(Math.min(halfV, halfH));
}

/** The default view of the whole volume box [0, extent]. A patient scan (a valid `orientation`, see
 *  anatomy.js) is seen from the front, superior up: the face. Any other volume gets a three-quarter view, z up,
 *  from the +y side (in RAS-stored medical volumes without orientation, +y is anterior). */
export function defaultCamera(extent, aspect = 4 / 3, fovy = 40, orientation = null) {
  if (orientation) return anatomicalView(extent, orientation, 'anterior', aspect, fovy);
  return viewFromDirection(extent, normalize([0.62, 0.78, 0.4]), Z_UP, aspect, fovy);
}

/** A view looking at the box centre from `direction` (unit vector from the centre towards the eye). */
export function viewFromDirection(extent, direction, up, aspect = 4 / 3, fovy = 40) {
  const target = scale(extent, 0.5);
  const radius = Math.max(length(target), 1e-6);
  const eye = add(target, scale(direction, framingDistance(radius, fovy, aspect)));
  return { eye, target, up: [...up], fovy };
}

/** The six axis views: the eye on the named side of the box. Top and bottom keep +y up on screen. */
export const AXIS_VIEWS = {
  '+x': { direction: [1, 0, 0], up: Z_UP },
  '-x': { direction: [-1, 0, 0], up: Z_UP },
  '+y': { direction: [0, 1, 0], up: Z_UP },
  '-y': { direction: [0, -1, 0], up: Z_UP },
  '+z': { direction: [0, 0, 1], up: [0, 1, 0] },
  '-z': { direction: [0, 0, -1], up: [0, 1, 0] },
};

export function axisView(extent, name, aspect, fovy = 40) {
  const v = AXIS_VIEWS[name];
  return viewFromDirection(extent, v.direction, v.up, aspect, fovy);
}

/** An anatomical view of a patient scan ('anterior', 'left', 'superior', ... : anatomy.js ANATOMICAL_VIEWS). */
export function anatomicalView(extent, orientation, name, aspect, fovy = 40) {
  const v = anatomicalDirection(orientation, name);
  return viewFromDirection(extent, v.direction, v.up, aspect, fovy);
}

/**
 * Turntable orbit: yaw about the vertical (world z, or a patient scan's superior axis: it stays vertical),
 * pitch about the camera's right axis, the pitch clamped so the eye never passes over a pole (which would flip
 * the picture upside down).
 */
export function orbitTurntable(camera, yaw, pitch, vertical = Z_UP) {
  const { right, up } = cameraBasis(camera);
  let offset = sub(camera.eye, camera.target);
  const distance = length(offset);
  const elevation = Math.asin(Math.max(-1, Math.min(1, dot(offset, vertical) / distance)));
  const limit = Math.PI / 2 - 1e-4;
  const newElevation = Math.max(-limit, Math.min(limit, elevation + pitch));
  // Positive pitch lifts the eye: rotating about -right moves the offset towards the vertical.
  offset = rotate(offset, right, -(newElevation - elevation));
  let newUp = rotate(up, right, -(newElevation - elevation));
  offset = rotate(offset, vertical, yaw);
  newUp = rotate(newUp, vertical, yaw);
  // Keep the vertical up on screen whenever the view is not straight down or up: the renderer
  // re-orthogonalises it.
  const eye = add(camera.target, offset);
  const up2 = Math.abs(dot(normalize(offset), vertical)) < 0.999 ? [...vertical] : newUp;
  return { ...camera, eye, up: up2 };
}

/** Maps a point in [-1, 1]² (y up) onto the virtual trackball (Shoemake's sphere with a hyperbolic rim). */
function trackballPoint(x, y) {
  const d2 = x * x + y * y;
  return d2 <= 0.5 ? [x, y, Math.sqrt(1 - d2)] : normalize([x, y, 0.5 / Math.sqrt(d2)]);
}

/** Arcball orbit between two pointer positions in [-1, 1]² (y up): the volume follows the pointer. */
export function orbitArcball(camera, from, to) {
  const p0 = trackballPoint(from[0], from[1]);
  const p1 = trackballPoint(to[0], to[1]);
  const axisCam = cross(p0, p1);
  const sinA = length(axisCam);
  if (sinA < 1e-9) return camera;
  const angle = Math.atan2(sinA, dot(p0, p1));
  const { forward, right, up } = cameraBasis(camera);
  // Camera coordinates: x right, y up, z towards the viewer (= -forward).
  const axisWorld = normalize(add(add(scale(right, axisCam[0]), scale(up, axisCam[1])), scale(forward, -axisCam[2])));
  // Moving the camera by the inverse rotation makes the object appear to turn by +angle.
  const offset = rotate(sub(camera.eye, camera.target), axisWorld, -angle);
  return { ...camera, eye: add(camera.target, offset), up: rotate(up, axisWorld, -angle) };
}

/** Pans by a screen offset in pixels of a view `viewHeight` pixels tall: the point under the pointer follows it. */
export function pan(camera, dxPixels, dyPixels, viewHeight) {
  const { right, up } = cameraBasis(camera);
  const distance = length(sub(camera.eye, camera.target));
  const worldPerPixel = (2 * distance * Math.tan((camera.fovy * Math.PI) / 360)) / Math.max(viewHeight, 1);
  const shift = add(scale(right, -dxPixels * worldPerPixel), scale(up, dyPixels * worldPerPixel));
  return { ...camera, eye: add(camera.eye, shift), target: add(camera.target, shift) };
}

/** Dolly towards the target by `factor` (< 1 closer), bounded so the eye never reaches the target. */
export function zoom(camera, factor, extent) {
  const offset = sub(camera.eye, camera.target);
  const distance = length(offset);
  const size = Math.max(length(extent), 1e-3);
  const newDistance = Math.max(size * 0.02, Math.min(size * 20, distance * factor));
  return { ...camera, eye: add(camera.target, scale(offset, newDistance / distance)) };
}

/** World point → [x, y] in a w × h view (CONVENTIONS §4's rays inverted); null behind the eye. */
export function project(camera, p, w, h) {
  const { forward, right, up } = cameraBasis(camera);
  const v = sub(p, camera.eye), z = dot(v, forward), t = Math.tan((camera.fovy * Math.PI) / 360) * z;
  if (z < 1e-9) return null;
  return [(1 + dot(v, right) / (t * (w / h))) * w / 2, (1 - dot(v, up) / t) * h / 2];
}
