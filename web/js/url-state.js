// The view state in the URL hash, so a link reopens the same view:
//   #dataset=head&eye=x,y,z&target=x,y,z&up=x,y,z&fovy=40&iso=60:e6cc99:1;90:ff4040:0.4
//    &degree=3&detail=0.5&roots=bernstein&precision=float&orbit=turntable
//    &clip=nx,ny,nz,offset,cap;...&crop=min,max,cap&inside=below&color=value&cmap=grey&crange=lo,hi&ruler=a,b
//    &second=NAME (with color=second_dataset)
// Written with history.replaceState (throttled) so dragging does not flood the back button's history.

const WRITE_INTERVAL_MS = 200;
const ROOTS = ['bernstein', 'sturm', 'march'];
const PRECISIONS = ['float', 'double'];
const ORBITS = ['turntable', 'arcball'];
const DETAILS = ['exact', '0.5', '2', 'fastest'];
const COLOR_BY = ['fixed', 'value', 'mean_curvature', 'gaussian_curvature', 'second_dataset'];
const COLORMAPS = ['viridis', 'grey', 'coolwarm'];

const num = (x) => String(Number(x.toPrecision(7)));
const vec = (v) => v.map(num).join(',');
const hex = (rgb) => rgb.map((c) => Math.round(Math.max(0, Math.min(1, c)) * 255).toString(16).padStart(2, '0')).join('');

export function rgbFromHex(text) {
  const m = /^#?([0-9a-f]{6})$/i.exec(text || '');
  if (!m) return null;
  const n = parseInt(m[1], 16);
  return [(n >> 16) / 255, ((n >> 8) & 255) / 255, (n & 255) / 255];
}
export const hexFromRgb = (rgb) => '#' + hex(rgb);

export function encodeViewState(s) {
  const parts = [`dataset=${encodeURIComponent(s.dataset)}`];
  if (s.camera) {
    parts.push(`eye=${vec(s.camera.eye)}`, `target=${vec(s.camera.target)}`, `up=${vec(s.camera.up)}`, `fovy=${num(s.camera.fovy)}`);
  }
  parts.push(`iso=${s.iso.map((i) => `${num(i.value)}:${hex(i.color)}:${num(i.opacity)}`).join(';')}`);
  parts.push(`degree=${s.degree}`, `detail=${s.detail}`, `roots=${s.roots}`, `precision=${s.precision}`, `orbit=${s.orbit}`);
  if (s.clip?.length) parts.push(`clip=${s.clip.map((p) => `${vec(p.normal)},${num(p.offset)},${+p.cap}`).join(';')}`);
  if (s.crop) parts.push(`crop=${vec(s.crop.min)},${vec(s.crop.max)},${+s.crop.cap}`);
  if (s.inside === 'below') parts.push('inside=below');
  if (s.colorBy !== 'fixed') parts.push(`color=${s.colorBy}`);
  if (s.colorBy === 'second_dataset') parts.push(`second=${encodeURIComponent(s.second)}`);
  if (s.colormap) parts.push(`cmap=${s.colormap}`);
  if (s.colorRange) parts.push(`crange=${vec(s.colorRange)}`);
  if (s.ruler) parts.push(`ruler=${vec(s.ruler[0])},${vec(s.ruler[1])}`);
  return parts.join('&');
}

/** n finite numbers separated by commas, else null. */
function parseNums(text, n = 3) {
  if (!text) return null;
  const v = text.split(',').map(Number);
  return v.length === n && v.every(Number.isFinite) ? v : null;
}

/** Reads what it can from a hash; anything missing or malformed is left out (the page's defaults fill it). */
export function decodeViewState(hash) {
  const params = new URLSearchParams(hash.replace(/^#/, ''));
  const out = {};
  if (params.get('dataset')) out.dataset = params.get('dataset');
  const eye = parseNums(params.get('eye')), target = parseNums(params.get('target'));
  if (eye && target) {
    const fovy = Number(params.get('fovy'));
    out.camera = { eye, target, up: parseNums(params.get('up')) || [0, 0, 1], fovy: fovy > 0 && fovy < 180 ? fovy : 40 };
  }
  if (params.has('iso')) {
    out.iso = params.get('iso').split(';').filter(Boolean).slice(0, 4).map((item) => {
      const [value, color, opacity] = item.split(':');
      const op = Number(opacity);
      return { value: Number(value), color: rgbFromHex(color) || [0.9, 0.9, 0.9], opacity: Number.isFinite(op) ? Math.max(0, Math.min(1, op)) : 1 };
    }).filter((i) => Number.isFinite(i.value));
  }
  const degree = Number(params.get('degree'));
  if ([1, 2, 3].includes(degree)) out.degree = degree;
  if (DETAILS.includes(params.get('detail'))) out.detail = params.get('detail');
  else if (params.get('level') === '0') out.detail = 'exact'; // a link from before the error budget
  if (ROOTS.includes(params.get('roots'))) out.roots = params.get('roots');
  if (PRECISIONS.includes(params.get('precision'))) out.precision = params.get('precision');
  if (ORBITS.includes(params.get('orbit'))) out.orbit = params.get('orbit');
  // A malformed plane is dropped, the others kept.
  if (params.has('clip')) {
    out.clip = params.get('clip').split(';').map((t) => parseNums(t, 5)).filter((v) => v && Math.hypot(...v.slice(0, 3)))
      .slice(0, 6).map((v) => { const l = Math.hypot(...v.slice(0, 3)); return { normal: v.slice(0, 3).map((x) => x / l), offset: v[3] / l, cap: !!v[4] }; });
  }
  const c = parseNums(params.get('crop'), 7);
  if (c && [0, 1, 2].every((k) => c[k] <= c[k + 3])) out.crop = { min: c.slice(0, 3), max: c.slice(3, 6), cap: !!c[6] };
  if (params.get('inside') === 'below') out.inside = 'below';
  if (COLOR_BY.includes(params.get('color'))) out.colorBy = params.get('color');
  if (params.get('second')) out.second = params.get('second'); // the page checks it is listed, on this grid
  if (COLORMAPS.includes(params.get('cmap'))) out.colormap = params.get('cmap');
  const range = parseNums(params.get('crange'), 2);
  if (range && range[0] < range[1]) out.colorRange = range;
  const ruler = parseNums(params.get('ruler'), 6);
  if (ruler) out.ruler = [ruler.slice(0, 3), ruler.slice(3)];
  return out;
}

/** Keeps location.hash following the state, at most once per WRITE_INTERVAL_MS, the last state always written. */
export class HashWriter {
  constructor() {
    this.pending = null;
    this.timer = null;
    this.lastWritten = location.hash.replace(/^#/, '');
  }

  update(state) {
    this.pending = encodeViewState(state);
    if (!this.timer) this.timer = setTimeout(() => this.flush(), WRITE_INTERVAL_MS);
  }

  flush() {
    clearTimeout(this.timer);
    this.timer = null;
    if (this.pending === null || this.pending === this.lastWritten) return;
    this.lastWritten = this.pending;
    history.replaceState(history.state, '', `${location.pathname}${location.search}#${this.pending}`);
    this.pending = null;
  }

  /** True when the hash changed under us (the user edited or pasted it), not by our own write. */
  isForeign() {
    return location.hash.replace(/^#/, '') !== this.lastWritten;
  }

  accept() {
    this.lastWritten = location.hash.replace(/^#/, '');
  }
}
