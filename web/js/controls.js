// The side panel's controls: dataset picker, the isosurface list and the rendering options. It reads and
// writes the view state only through the host, so URL restores, resets and the tests all take the same path.
import { drawHistogram } from './histogram.js';
import { hexFromRgb, rgbFromHex } from './url-state.js';

export const MAX_ISOSURFACES = 4;
const SLIDER_STEPS = 1000;
const PALETTE = [[0.9, 0.8, 0.6], [0.85, 0.3, 0.25], [0.3, 0.6, 0.9], [0.5, 0.8, 0.45]];

const $ = (id) => document.getElementById(id);
const formatNumber = (x) => (Math.abs(x) >= 1000 || Number.isInteger(x) ? String(Math.round(x * 100) / 100) : String(Number(x.toPrecision(5))));
const formatTriple = (v) => v.map(formatNumber).join('×');

export function describeDataset(d) {
  const unit = d.unit ? ` ${d.unit}` : '';
  const what = [d.modality, d.description].filter(Boolean).join(' · ');
  return `${what ? what + ': ' : ''}${formatTriple(d.dims)} samples, spacing ${formatTriple(d.spacing)}, values ${formatNumber(d.value_range[0])} … ${formatNumber(d.value_range[1])}${unit}`;
}

const SKIN = [0.93, 0.76, 0.64];
const BONE = [0.96, 0.93, 0.85];
/** CT presets (HU; why these values: web/README.md). */
export const CT_PRESETS = {
  skin: [{ value: -500, color: SKIN, opacity: 1 }],
  bone: [{ value: 300, color: BONE, opacity: 1 }],
  'skin+bone': [{ value: -500, color: SKIN, opacity: 0.35 }, { value: 300, color: BONE, opacity: 1 }],
};

/** A value for a new surface: away from the existing ones, at a populated part of the histogram. */
export function suggestNewIsovalue(dataset, existing) {
  const [lo, hi] = dataset.value_range;
  let best = (lo + hi) / 2, bestScore = -Infinity;
  for (let i = 8; i < 248; i += 4) {
    const value = lo + ((i + 0.5) / 256) * (hi - lo);
    const gap = Math.min(...existing.map((e) => Math.abs(e - value)), hi - lo) / (hi - lo);
    const score = Math.min(gap, 0.25) * 4 + (dataset.histogram[i] > 0 ? 0.5 : 0);
    if (score > bestScore) { bestScore = score; best = value; }
  }
  return best;
}

/**
 * host: { state(): the view state, dataset(): the current dataset's description, orientation(): its patient
 *   orientation or null, update(change(state), {interactive, eventAt}), endInteraction(), selectDataset(name) }
 */
export class Controls {
  constructor(host) {
    this.host = host;
    this.datasetSelect = $('dataset');
    this.isoList = $('iso-list');
    this.addButton = $('add-iso');
    this.datasetSelect.addEventListener('change', () => host.selectDataset(this.datasetSelect.value));
    this.presetBox = $('ct-presets');
    this.presetBox.querySelectorAll('[data-preset]').forEach((b) => b.addEventListener('click', () => this.applyPreset(b.dataset.preset)));
    this.addButton.addEventListener('click', () => this.addSurface());
    for (const [key, parse] of [['degree', Number], ['detail', String], ['roots', String], ['precision', String], ['orbit', String]]) {
      $(key).addEventListener('change', (e) => host.update((s) => { s[key] = parse(e.target.value); }));
    }
    addEventListener('resize', () => this.redrawHistograms());
  }

  setDatasets(list) {
    this.datasetSelect.replaceChildren(...list.map((d) => {
      const option = new Option(`${d.name} (${formatTriple(d.dims)})`, d.name);
      option.title = describeDataset(d);
      return option;
    }));
  }

  /** Brings every control in line with the state (after a dataset change, a URL restore, add/remove). */
  render() {
    const s = this.host.state();
    const d = this.host.dataset();
    if (!d) return;
    this.datasetSelect.value = s.dataset;
    $('dataset-info').textContent = describeDataset(d);
    $('degree').value = String(s.degree);
    $('detail').value = s.detail;
    $('roots').value = s.roots;
    $('precision').value = s.precision;
    $('orbit').value = s.orbit;
    $('orbit').querySelector('[value=turntable]').textContent = this.host.orientation() ? 'turntable (superior up)' : 'turntable (z stays up)';
    this.renderPresets(d, s);
    this.isoList.replaceChildren(...s.iso.map((iso, index) => this.surfaceEditor(iso, index, d)));
    this.addButton.disabled = s.iso.length >= MAX_ISOSURFACES;
    // The server draws its suggested surface for an empty list, so the last surface stays.
    if (s.iso.length === 1) this.isoList.querySelector('.remove').disabled = true;
    this.redrawHistograms();
  }

  surfaceEditor(iso, index, dataset) {
    const [lo, hi] = dataset.value_range;
    const span = hi - lo || 1;
    const name = `Surface ${index + 1}`;
    const box = document.createElement('fieldset');
    box.className = 'iso';
    box.dataset.index = index;
    box.innerHTML = `<legend>${name}</legend>
      <div class="slider"><canvas aria-hidden="true"></canvas>
        <input type="range" class="value-slider" min="0" max="${SLIDER_STEPS}" step="1" aria-label="${name} isovalue (slider)"></div>
      <div class="row">
        <label>Isovalue <input type="number" class="value-number" step="any" min="${lo}" max="${hi}"></label>
        <label>Colour <input type="color" class="color"></label>
      </div>
      <div class="row">
        <label>Opacity <input type="range" class="opacity" min="0" max="1" step="0.05"></label>
        <button type="button" class="remove" aria-label="Remove ${name}">Remove</button>
      </div>`;
    const slider = box.querySelector('.value-slider');
    const number = box.querySelector('.value-number');
    const color = box.querySelector('.color');
    const opacity = box.querySelector('.opacity');
    const histogram = box.querySelector('canvas');
    const fraction = (v) => Math.max(0, Math.min(1, (v - lo) / span));
    const show = (v) => {
      slider.value = String(Math.round(fraction(v) * SLIDER_STEPS));
      number.value = formatNumber(v);
      slider.setAttribute('aria-valuetext', formatNumber(v));
      drawHistogram(histogram, dataset.histogram, fraction(v));
    };
    show(iso.value);
    color.value = hexFromRgb(iso.color);
    opacity.value = String(iso.opacity);
    histogram.redraw = () => drawHistogram(histogram, dataset.histogram, fraction(this.host.state().iso[index]?.value ?? lo));

    const setIso = (patch, interactive, eventAt) => this.host.update((s) => { Object.assign(s.iso[index], patch); }, { interactive, eventAt });
    slider.addEventListener('input', (e) => {
      const value = lo + (Number(slider.value) / SLIDER_STEPS) * span;
      show(value);
      setIso({ value }, true, e.timeStamp);
    });
    slider.addEventListener('change', () => this.host.endInteraction());
    number.addEventListener('change', () => {
      const value = Number(number.value);
      if (!Number.isFinite(value)) return show(this.host.state().iso[index].value);
      show(value);
      setIso({ value }, false);
    });
    color.addEventListener('input', (e) => setIso({ color: rgbFromHex(color.value) }, true, e.timeStamp));
    color.addEventListener('change', () => this.host.endInteraction());
    opacity.addEventListener('input', (e) => setIso({ opacity: Number(opacity.value) }, true, e.timeStamp));
    opacity.addEventListener('change', () => this.host.endInteraction());
    box.querySelector('.remove').addEventListener('click', () => {
      this.host.update((s) => { s.iso.splice(index, 1); });
      this.render();
      (this.isoList.querySelector('.value-slider') || this.addButton).focus();
    });
    return box;
  }

  /** Presets for HU datasets; one outside the values is disabled. */
  renderPresets(d, s) {
    this.presetBox.hidden = d.unit !== 'HU';
    if (this.presetBox.hidden) return;
    const [lo, hi] = d.value_range;
    this.presetBox.querySelectorAll('[data-preset]').forEach((b) => {
      const preset = CT_PRESETS[b.dataset.preset];
      const values = preset.map((p) => `${p.value} HU`).join(' and ');
      const outside = preset.some((p) => p.value <= lo || p.value >= hi);
      b.disabled = outside;
      b.title = outside ? `${values}: outside this scan's values` : `Isosurfaces at ${values}`;
      const same = preset.length === s.iso.length && preset.every((p, i) => p.value === s.iso[i].value);
      b.setAttribute('aria-pressed', String(same));
    });
  }

  applyPreset(name) {
    const preset = CT_PRESETS[name];
    if (!preset) return;
    this.host.update((s) => { s.iso = preset.map((p) => ({ value: p.value, color: [...p.color], opacity: p.opacity })); });
    this.render();
  }

  addSurface() {
    const s = this.host.state();
    if (s.iso.length >= MAX_ISOSURFACES) return;
    const d = this.host.dataset();
    const value = suggestNewIsovalue(d, s.iso.map((i) => i.value));
    // New surfaces are half transparent so that nested surfaces stay visible through each other.
    this.host.update((st) => { st.iso.push({ value, color: [...PALETTE[st.iso.length % PALETTE.length]], opacity: 0.5 }); });
    this.render();
    const sliders = this.isoList.querySelectorAll('.value-slider');
    sliders[sliders.length - 1]?.focus();
  }

  redrawHistograms() {
    requestAnimationFrame(() => this.isoList.querySelectorAll('.slider canvas').forEach((c) => c.redraw && c.redraw()));
  }
}

export function defaultSurface(dataset) {
  return { value: dataset.suggested_isovalue, color: [...PALETTE[0]], opacity: 1 };
}
