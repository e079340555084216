// The frame header's `legend`: a bar of the named map and its ends' values. The maps are the renderer's, sampled
// at a few points: enough for a bar, and for tests to tell which colour means what.
import { fmt } from './clip.js';

const HEX = {
  viridis: '440154472d7b3b528b2c728e21918c28ae805ec962addc30fde725',
  coolwarm: '3b4cc08db0feddddddf49a7bb40426',
  grey: '141414ffffff', // from 0.08: a shaded cap stays readable
};
export const MAPS = {};
for (const k in HEX) MAPS[k] = HEX[k].match(/.{6}/g).map((c) => [0, 2, 4].map((i) => parseInt(c.slice(i, i + 2), 16)));

/** The map's colour at t in [0, 1] (clamped), [r, g, b] in 0..255. */
export function mapColor(name, t) {
  const p = MAPS[name] || MAPS.grey;
  const x = Math.max(0, Math.min(1, t)) * (p.length - 1), i = Math.min(p.length - 2, Math.floor(x));
  return p[i].map((c, k) => c + (p[i + 1][k] - c) * (x - i));
}

export class Legend {
  constructor(element) {
    this.element = element;
    this.key = '';
  }

  /** legend: the header's (absent: nothing to explain); units: the dataset's {value, length}, second: the second
   *  dataset's listing. */
  show(legend, { value, length, second }) {
    const L = this.last = legend || {}, rows = [];
    const u = (t, x) => t + (x ? ` (${x})` : '');
    const title = { value: u('value', value), mean_curvature: u('mean curvature', length && `1/${length}`), gaussian_curvature: u('Gaussian curvature', length && `1/${length}²`),
      second_dataset: u(`second dataset ${second?.name}`, second?.unit) };
    if (title[L.by]) rows.push([title[L.by], L.colormap, L.range]);
    // Caps show the value (the second field's when colouring by it): a bar of their own unless the surfaces' reads
    // the same.
    const cap = title[L.by === 'second_dataset' ? L.by : 'value'];
    if (L.caps && !(cap === title[L.by] && L.cap_colormap === L.colormap && `${L.cap_range}` === `${L.range}`)) rows.push([`cap: ${cap}`, L.cap_colormap, L.cap_range]);
    const key = JSON.stringify(rows);
    if (key === this.key) return;
    this.key = key;
    this.element.hidden = !rows.length;
    this.element.replaceChildren(...rows.filter((r) => r[2]?.length === 2).map(([t, map, range]) => {
      const div = document.createElement('div');
      div.innerHTML = '<div></div><div class="bar"></div><span></span><span></span>';
      div.firstChild.textContent = t;
      div.children[1].style.background = `linear-gradient(to right,${(MAPS[map] || MAPS.grey).map((c) => `rgb(${c})`)})`;
      div.querySelectorAll('span').forEach((s, i) => { s.textContent = fmt(range[i]); });
      return div;
    }));
  }
}
