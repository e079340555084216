// Clip planes: the list (position, flip, cap, remove) and their handles on the view, dragged along the normal
// (Alt + drag anywhere: the last plane touched). A plane is the request's {normal (unit), offset, cap}: it keeps
// n·x ≤ offset.
import { project, cameraBasis } from './camera.js';
import { add, sub, scale, dot, length } from './vec3.js';

export const fmt = (x) => String(Number(x.toPrecision(4)));

export function svgEl(tag, attrs) {
  const e = document.createElementNS('http://www.w3.org/2000/svg', tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  return e;
}

/** The offsets at which a plane of unit normal n touches the box [0, e]: [min, max] of n·corner. */
export function offsetRange(n, e) {
  let lo = 0, hi = 0;
  for (let k = 0; k < 3; k++) { const a = n[k] * e[k]; if (a < 0) lo += a; else hi += a; }
  return [lo, hi];
}

export class ClipPlanes {
  constructor(host, svg) {
    this.host = host;
    this.svg = svg;
    this.g = svg.appendChild(svgEl('g'));
    this.list = document.getElementById('clip-list');
    this.active = 0;
    this.shows = [];
    (this.adders = document.querySelectorAll('[data-plane]')).forEach((b) => b.addEventListener('click', () => this.add(b.dataset.plane)));
    // Captured above the canvas: before its camera gestures.
    svg.parentNode.addEventListener('pointerdown', (e) => {
      const n = host.state()?.clip.length;
      if (e.altKey && n && e.target.id === 'view') this.drag(e, Math.min(this.active, n - 1));
    }, true);
  }

  /** 'x' | 'y' | 'z': across that axis through the box centre; 'view': across the view, the near half cut away. */
  add(kind) {
    const s = this.host.state();
    if (!s || s.clip.length > 5) return;
    const normal = kind === 'view' ? scale(cameraBasis(s.camera).forward, -1) : [0, 1, 2].map((k) => +(k === 'xyz'.indexOf(kind)));
    this.host.update((st) => { st.clip.push({ normal, offset: dot(normal, scale(this.host.extent(), 0.5)), cap: true }); });
    this.active = s.clip.length - 1;
    this.render();
  }

  render() {
    const { clip } = this.host.state();
    this.shows = [];
    this.list.replaceChildren(...clip.map((p, i) => this.row(p, i)));
    this.adders.forEach((b) => { b.disabled = clip.length > 5; });
  }

  row(p, i) {
    const box = document.createElement('div');
    box.className = 'plane';
    const k = p.normal.findIndex((c) => Math.abs(c) > 0.9999), sign = k < 0 ? 1 : Math.sign(p.normal[k]);
    // An axis plane's slider shows its position on the axis (x ≥ 5 reads 5, its offset being −5).
    const [a, b] = offsetRange(p.normal, this.host.extent()).map((x) => x * sign).sort((x, y) => x - y);
    const n = ` plane ${i + 1}`;
    box.innerHTML = `${k < 0 ? 'n·x' : 'xyz'[k]} ${sign > 0 ? '≤' : '≥'}<input type="range" min="${a}" max="${b}" step="any" aria-label="Position of${n}"><output></output><button aria-label="Flip${n}" title="Keep the other side">⇅</button><label><input type="checkbox"${p.cap ? ' checked' : ''} aria-label="Cap${n}">cap</label><button aria-label="Remove${n}">×</button>`;
    const [slider, cap] = box.querySelectorAll('input');
    const [flip, remove] = box.querySelectorAll('button');
    const show = this.shows[i] = (offset) => { box.querySelector('output').textContent = fmt(slider.value = offset * sign); };
    show(p.offset);
    const set = (change, opts) => { this.active = i; this.host.update((s) => change(s.clip[i]), opts); };
    slider.addEventListener('input', (ev) => {
      const offset = slider.value * sign;
      show(offset);
      set((q) => { q.offset = offset; }, { interactive: true, eventAt: ev.timeStamp });
    });
    slider.addEventListener('change', () => this.host.endInteraction());
    cap.addEventListener('change', () => set((q) => { q.cap = cap.checked; }));
    flip.addEventListener('click', () => { set((q) => { q.normal = q.normal.map((x) => -x); q.offset = -q.offset; }); this.render(); });
    remove.addEventListener('click', () => { this.host.update((s) => { s.clip.splice(i, 1); }); this.render(); });
    return box;
  }

  /** The handle: the plane's point nearest the box centre (a) and a stroke along the normal (to b). */
  geometry(p, camera) {
    const e = this.host.extent(), c = scale(e, 0.5), len = 0.12 * length(e), w = this.svg.clientWidth, h = this.svg.clientHeight;
    const q = sub(c, scale(p.normal, dot(p.normal, c) - p.offset));
    return { len, a: project(camera, q, w, h), b: project(camera, add(q, scale(p.normal, len)), w, h) };
  }

  draw(camera) {
    this.g.replaceChildren(...this.host.state().clip.flatMap((p, i) => {
      const { a, b } = this.geometry(p, camera);
      if (!a || !b) return [];
      const handle = svgEl('circle', { cx: a[0], cy: a[1], r: 7, class: 'handle' });
      handle.addEventListener('pointerdown', (ev) => this.drag(ev, i));
      return [svgEl('line', { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }), handle];
    }));
  }

  /** Drags plane i by the pointer's motion along the normal's direction on screen (on the window: the handles
   *  are replaced while it moves). */
  drag(ev, i) {
    ev.preventDefault();
    ev.stopPropagation();
    this.active = i;
    const { camera: cam, clip } = this.host.state(), p = clip[i];
    const { len, a, b } = this.geometry(p, cam);
    let d = a && b ? sub([...b, 0], [...a, 0]) : [0, 0, 0];
    // The normal points (nearly) at the eye: 40 px up on screen move the plane len towards the viewer.
    if (length(d) < 3) d = [0, dot(p.normal, cameraBasis(cam).forward) < 0 ? -40 : 40, 0];
    const [lo, hi] = offsetRange(p.normal, this.host.extent()), start = p.offset;
    const move = (m) => {
      const offset = Math.max(lo, Math.min(hi, start + (dot([m.clientX - ev.clientX, m.clientY - ev.clientY, 0], d) / dot(d, d)) * len));
      this.host.update((s) => { if (s.clip[i]) s.clip[i].offset = offset; }, { interactive: true, eventAt: m.timeStamp });
      this.shows[i]?.(offset);
    };
    const ac = new AbortController(), o = { signal: ac.signal };
    const up = () => { ac.abort(); this.host.endInteraction(); };
    addEventListener('pointermove', move, o);
    addEventListener('pointerup', up, o);
    addEventListener('pointercancel', up, o);
  }
}
