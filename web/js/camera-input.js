// Mouse, touch and wheel on the view become camera moves. Pointer events cover mouse, pen and touch alike:
// one pointer orbits (shift or right button pans), two pointers pinch-zoom and pan together. A press that
// does not move is a click, which picks.
import { orbitTurntable, orbitArcball, pan, zoom } from './camera.js';

const CLICK_SLOP_PX = 4; // movement under this still counts as a click
const WHEEL_IDLE_MS = 120; // the wheel gesture ends after this long without a wheel event
const ORBIT_RADIANS_PER_PX = 0.008;

/**
 * host: { camera(): current camera, setCamera(camera, eventAt), endInteraction(), pick(xCss, yCss),
 *         mode(): 'turntable' | 'arcball', extent(): world extent, vertical(): the turntable's up axis }
 */
export class CameraInput {
  constructor(element, host) {
    this.element = element;
    this.host = host;
    this.pointers = new Map(); // pointerId → {x, y}
    this.gesture = null;
    this.wheelTimer = null;
    element.addEventListener('pointerdown', (e) => this.onDown(e));
    element.addEventListener('pointermove', (e) => this.onMove(e));
    element.addEventListener('pointerup', (e) => this.onUp(e));
    element.addEventListener('pointercancel', (e) => this.onUp(e, true));
    element.addEventListener('wheel', (e) => this.onWheel(e), { passive: false });
    element.addEventListener('contextmenu', (e) => e.preventDefault()); // right drag pans
  }

  local(e) {
    const rect = this.element.getBoundingClientRect();
    return { x: e.clientX - rect.left, y: e.clientY - rect.top, width: rect.width, height: rect.height };
  }

  onDown(e) {
    if (e.pointerType === 'mouse' && e.button !== 0 && e.button !== 2) return;
    try {
      this.element.setPointerCapture(e.pointerId); // keeps the drag when the pointer leaves the canvas
    } catch {
      // Synthetic events (scripts, tests) have no capturable pointer: the drag still works inside the canvas.
    }
    this.element.focus({ preventScroll: true });
    const p = this.local(e);
    this.pointers.set(e.pointerId, p);
    if (this.pointers.size === 1) {
      const panning = e.button === 2 || e.shiftKey;
      this.gesture = { kind: panning ? 'pan' : 'orbit', start: p, last: p, moved: false };
    } else if (this.pointers.size === 2) {
      this.gesture = { kind: 'pinch', moved: true, ...this.pinchState() };
    }
    e.preventDefault();
  }

  pinchState() {
    const [a, b] = [...this.pointers.values()];
    return { spread: Math.hypot(a.x - b.x, a.y - b.y), middle: { x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 } };
  }

  onMove(e) {
    if (!this.pointers.has(e.pointerId) || !this.gesture) return;
    const p = this.local(e);
    this.pointers.set(e.pointerId, p);
    const g = this.gesture;
    let camera = this.host.camera();
    if (g.kind === 'pinch') {
      if (this.pointers.size < 2) return;
      const now = this.pinchState();
      if (g.spread > 0 && now.spread > 0) camera = zoom(camera, g.spread / now.spread, this.host.extent());
      camera = pan(camera, now.middle.x - g.middle.x, now.middle.y - g.middle.y, p.height);
      Object.assign(g, now);
    } else {
      if (!g.moved && Math.hypot(p.x - g.start.x, p.y - g.start.y) < CLICK_SLOP_PX) return;
      g.moved = true;
      const dx = p.x - g.last.x, dy = p.y - g.last.y;
      if (g.kind === 'pan') camera = pan(camera, dx, dy, p.height);
      else if (this.host.mode() === 'arcball') camera = orbitArcball(camera, this.unit(g.last), this.unit(p));
      else camera = orbitTurntable(camera, -dx * ORBIT_RADIANS_PER_PX, dy * ORBIT_RADIANS_PER_PX, this.host.vertical());
      g.last = p;
    }
    this.host.setCamera(camera, e.timeStamp);
  }

  /** Pointer position in [-1, 1]² with y up, scaled by the shorter side so the trackball stays round. */
  unit(p) {
    const s = Math.min(p.width, p.height) / 2;
    return [(p.x - p.width / 2) / s, (p.height / 2 - p.y) / s];
  }

  onUp(e, cancelled = false) {
    if (!this.pointers.has(e.pointerId)) return;
    this.pointers.delete(e.pointerId);
    const g = this.gesture;
    if (!g) return;
    if (this.pointers.size === 1 && g.kind === 'pinch') {
      // One finger lifted from a pinch: the other carries on orbiting from where it is.
      const rest = [...this.pointers.values()][0];
      this.gesture = { kind: 'orbit', start: rest, last: rest, moved: true };
      return;
    }
    if (this.pointers.size > 0) return;
    this.gesture = null;
    if (g.moved) this.host.endInteraction();
    else if (!cancelled && e.button !== 2) {
      const p = this.local(e);
      this.host.pick(p.x, p.y, p.width, p.height);
    }
  }

  onWheel(e) {
    e.preventDefault();
    // Lines and pages (Firefox, some mice) scale to roughly the pixel deltas of a trackpad.
    const pixels = e.deltaY * (e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1);
    const factor = Math.exp(Math.max(-1, Math.min(1, pixels * 0.0015)));
    this.host.setCamera(zoom(this.host.camera(), factor, this.host.extent()), e.timeStamp);
    clearTimeout(this.wheelTimer);
    this.wheelTimer = setTimeout(() => this.host.endInteraction(), WHEEL_IDLE_MS);
  }
}
