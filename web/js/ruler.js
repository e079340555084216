// The ruler: in measure mode two picks make one between the points the server reported, drawn projected with
// the camera, its length in the pick panel, kept in the URL (state.ruler = [a, b]).
import { project } from './camera.js';
import { sub, length } from './vec3.js';
import { svgEl, fmt } from './clip.js';

/** Patient scans (DICOM, NIfTI with orientation) are spaced in mm; a listing's length_unit would say. */
export const lengthUnit = (d) => d?.length_unit || (d?.orientation ? 'mm' : '');

export class Ruler {
  constructor(host, svg, button) {
    this.host = host;
    this.svg = svg;
    this.g = svg.appendChild(svgEl('g', { class: 'ruler' }));
    this.button = button;
    this.toggle(false);
    button.addEventListener('click', () => this.toggle());
  }

  /** Measuring starts afresh: the old ruler goes (so a second press, cancelling, leaves none). */
  toggle(on = !this.measuring) {
    if (on) this.host.update((s) => { s.ruler = null; });
    this.measuring = on;
    this.first = null;
    this.button.setAttribute('aria-pressed', on);
  }

  /** A pick answer: while measuring, a hit is an end; the second makes the ruler and ends the mode. */
  add(pick) {
    if (!this.measuring || !pick.hit) return;
    const a = this.first;
    if (!a) return (this.first = pick.world);
    this.host.update((s) => { s.ruler = [a, pick.world]; });
    this.toggle(false);
  }

  text() {
    const r = this.host.state().ruler, u = lengthUnit(this.host.dataset());
    return r && `${fmt(length(sub(r[0], r[1])))} ${u || 'world units'}`;
  }

  /** The pick panel's lines. */
  lines() {
    const t = this.measuring ? `click the ${this.first ? 'second' : 'first'} point` : this.text();
    return t ? [`ruler     ${t}`] : [];
  }

  draw(camera) {
    const r = this.host.state().ruler, w = this.svg.clientWidth, h = this.svg.clientHeight;
    const [a, b] = r ? r.map((p) => project(camera, p, w, h)) : [];
    if (!a || !b) return this.g.replaceChildren();
    const label = svgEl('text', { x: (a[0] + b[0]) / 2 + 8, y: (a[1] + b[1]) / 2 - 8 });
    label.textContent = this.text();
    this.g.replaceChildren(svgEl('line', { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }), label);
  }
}
