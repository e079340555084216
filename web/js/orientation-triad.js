// The orientation triad: the patient's axes from the camera basis, labelled L/R, A/P, S/I, in the view's corner.
// A label pointing at the viewer sits in the middle, one pointing away is hidden. Only for oriented datasets.
import { cameraBasis } from './camera.js';
import { triadLabels } from './anatomy.js';

const SIZE = 112;
const AXIS_PX = 34; // the length of a half-axis of unit length lying in the screen plane
const LABEL_PX = 45;
const ALONG_VIEW = 0.2; // a projection shorter than this (of 1) counts as pointing along the view
const NAMES = { L: 'left', R: 'right', A: 'anterior', P: 'posterior', S: 'superior', I: 'inferior' };
const AXIS_OF = { L: 'lr', R: 'lr', A: 'ap', P: 'ap', S: 'si', I: 'si' };

export class OrientationTriad {
  constructor(container) {
    // An HTML box (`hidden` is an HTML attribute) around the SVG.
    this.element = Object.assign(document.createElement('div'), { className: 'triad', id: 'triad', hidden: true });
    this.element.innerHTML = `<svg viewBox="0 0 ${SIZE} ${SIZE}" width="${SIZE}" height="${SIZE}" role="img">${Object.keys(NAMES).map((l) =>
      `<g class="${AXIS_OF[l]}"><line/><text class="triad-label" data-letter="${l}">${l}</text><title>${l}: the patient's ${NAMES[l]} side</title></g>`).join('')}</svg>`;
    this.svg = this.element.firstChild;
    this.items = {};
    for (const text of this.svg.querySelectorAll('text')) {
      const group = text.parentNode;
      this.items[text.dataset.letter] = { group, line: group.querySelector('line'), text };
    }
    this.labels = [];
    container.append(this.element);
  }

  /** Redraws for this camera; `orientation` null hides the triad. */
  update(camera, orientation) {
    if (!orientation || !camera) {
      this.element.hidden = true;
      this.labels = [];
      return;
    }
    this.element.hidden = false;
    const c = SIZE / 2;
    this.labels = triadLabels(orientation, cameraBasis(camera));
    // Back to front, so the ends towards the viewer are drawn over the others.
    for (const l of [...this.labels].sort((a, b) => a.toward - b.toward)) {
      const { group, line, text } = this.items[l.letter];
      const along = Math.hypot(l.x, l.y) < ALONG_VIEW;
      [c, c, c + l.x * AXIS_PX, c - l.y * AXIS_PX].forEach((v, i) => line.setAttribute(['x1', 'y1', 'x2', 'y2'][i], v));
      line.style.display = along ? 'none' : '';
      const [x, y] = along ? [c, c] : [c + l.x * LABEL_PX, c - l.y * LABEL_PX];
      text.setAttribute('x', x.toFixed(1));
      text.setAttribute('y', y.toFixed(1));
      // Pointing away along the view: hidden behind the middle; pointing into the screen: dimmed.
      group.style.display = along && l.toward < 0 ? 'none' : '';
      group.classList.toggle('behind', !along && l.toward < -0.1);
      group.classList.toggle('facing', along && l.toward > 0);
      this.svg.append(group);
    }
    this.svg.setAttribute('aria-label', this.describe());
  }

  /** "Orientation: screen right L, screen up S, towards you A" — the label nearest each screen direction. */
  describe() {
    const best = (score) => this.labels.reduce((a, b) => (score(b) > score(a) ? b : a)).letter;
    const right = best((l) => l.x), up = best((l) => l.y), toward = best((l) => l.toward);
    return `Orientation: screen right ${NAMES[right]} (${right}), screen up ${NAMES[up]} (${up}), towards you ${NAMES[toward]} (${toward})`;
  }
}
