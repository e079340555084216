// Crop box, colouring and the solid's side; the render fields of looking inside, only those not at their default
// (a plain view's request stays as it was).
const $ = (id) => document.getElementById(id);

/** The datasets but d on d's grid (same dims and spacing): the ones the server takes as its second_dataset. */
export const sameGrid = (all, d) => all.filter((x) => x !== d && x.dims && `${x.dims}/${x.spacing}` === `${d?.dims}/${d?.spacing}`);

export function lookBody(s) {
  const b = {};
  if (s.clip.length) b.clip = s.clip.map(({ normal, offset, cap }) => ({ normal, offset, cap }));
  if (s.crop) b.crop = { min: [...s.crop.min], max: [...s.crop.max], cap: s.crop.cap }; // copied: sliders edit the state's
  if (s.inside === 'below') b.inside = 'below';
  if (s.colorBy !== 'fixed') {
    b.color_by = s.colorBy;
    if (s.colormap) b.colormap = s.colormap; // else the server's: coolwarm for curvature, viridis for value
    if (s.colorRange) b.color_range = s.colorRange; // else the data's values, or ±1/(4·spacing) for curvature
    if (s.colorBy === 'second_dataset') b.second_dataset = s.second; // its values colour surfaces and caps
  }
  return b;
}

export class LookControls {
  constructor(host) {
    this.host = host;
    // Per axis two sliders on one track (world units): the box's min and max.
    $('crop').insertAdjacentHTML('afterbegin', [...'xyz'].map((a, k) => `<div class="range2">${a}<span>${['min', 'max'].map((end) =>
      `<input type="range" step="any" data-k="${k}" data-end="${end}" aria-label="Crop ${a} ${end}">`).join('')}</span><output></output></div>`).join(''));
    this.sliders = [...$('crop').querySelectorAll('[data-k]')];
    for (const input of this.sliders) {
      input.addEventListener('input', (e) => this.cropInput(input, e.timeStamp));
      input.addEventListener('change', () => host.endInteraction());
    }
    const on = (id, change, redraw = true) => $(id).addEventListener('change', (e) => { host.update((s) => change(s, e.target)); if (redraw) this.render(); });
    on('crop-on', (s, t) => { s.crop = t.checked ? { min: [0, 0, 0], max: [...host.extent()], cap: $('crop-cap').checked } : null; });
    on('crop-cap', (s, t) => { if (s.crop) s.crop.cap = t.checked; });
    on('color-by', (s, t) => {
      s.colorBy = t.value;
      const c = this.choices();
      if (t.value === 'second_dataset' && !c.some((d) => d.name === s.second)) s.second = c[0].name; // offered only with one
    });
    on('second', (s, t) => { s.second = t.value; });
    on('colormap', (s, t) => { s.colormap = t.value; });
    on('inside', (s, t) => { s.inside = t.value; });
    // Both ends in order, or none: the automatic range (not redrawn: one end typed waits for the other).
    const range = (s) => { const [lo, hi] = [$('range-lo').value, $('range-hi').value]; s.colorRange = lo && hi && +lo < +hi ? [+lo, +hi] : null; };
    on('range-lo', range, 0);
    on('range-hi', range, 0);
    $('degree').addEventListener('change', () => this.render());
  }

  choices() {
    return sameGrid(this.host.datasets(), this.host.dataset());
  }

  cropInput(input, eventAt) {
    const k = input.dataset.k, v = +input.value;
    this.host.update(({ crop }) => {
      // The handles do not cross: the one moved stops at the other.
      if (input.dataset.end === 'min') crop.min[k] = Math.min(v, crop.max[k]);
      else crop.max[k] = Math.max(v, crop.min[k]);
    }, { interactive: true, eventAt });
    this.render();
  }

  render() {
    const s = this.host.state(), e = this.host.extent(), c = s.crop;
    $('crop-on').checked = !!c;
    $('crop').hidden = !c;
    if (c) {
      $('crop-cap').checked = c.cap;
      for (const input of this.sliders) {
        const k = input.dataset.k;
        input.max = e[k];
        input.value = c[input.dataset.end][k];
        input.parentNode.nextSibling.textContent = `${+c.min[k].toFixed(1)}–${+c.max[k].toFixed(1)}`;
      }
    }
    // Curvature needs a smooth field: the server refuses it at degree 1; a second dataset, one on this grid.
    const near = this.choices();
    for (const o of $('color-by').options) o.disabled = o.value.includes('curv') ? s.degree === 1 : o.value === 'second_dataset' && !near.length;
    $('color-by').lastElementChild.title = near.length ? '' : 'No other dataset has this grid (dims and spacing)';
    $('second').replaceChildren(...near.map((d) => new Option(d.name)));
    $('second').value = s.second;
    $('second').hidden = $('second').labels[0].hidden = s.colorBy !== 'second_dataset';
    $('color-by').value = s.colorBy;
    $('colormap').value = s.colormap;
    $('inside').value = s.inside;
    [$('range-lo').value, $('range-hi').value] = s.colorRange || ['', ''];
  }
}
