// Wires the modules together and owns the one view state that the controls, camera input, URL and renders share.
import { Connection } from './connection.js';
import { RenderPacer } from './render-pacer.js';
import { FrameView } from './frame-view.js';
import { CameraInput } from './camera-input.js';
import { defaultCamera, axisView, anatomicalView, orbitTurntable, pan, zoom } from './camera.js';
import { validOrientation, superiorAxis, ANATOMICAL_VIEWS } from './anatomy.js';
import { OrientationTriad } from './orientation-triad.js';
import { Uploader } from './upload.js';
import { Controls, defaultSurface } from './controls.js';
import { HashWriter, decodeViewState } from './url-state.js';
import { PickPanel } from './pick.js';
import { Overlay } from './overlay.js';
import { StatusBar } from './status-bar.js';
import { HelpDialog, installShortcuts } from './help.js';
import { saveFrame, saveDepth } from './save.js';
import { ClipPlanes } from './clip.js';
import { LookControls, lookBody, sameGrid } from './look.js';
import { Legend } from './legend.js';
import { Ruler, lengthUnit } from './ruler.js';

const $ = (id) => document.getElementById(id);
const GESTURE_IDLE_MS = 150; // keyboard and resize "gestures" end after this long without a new event
const BUSY_RETRY_MS = 300;

const token = new URLSearchParams(location.search).get('token') || '';
const connection = new Connection({ token, dataset: decodeViewState(location.hash).dataset || '' });
const pacer = new RenderPacer((message) => connection.send(message));
const frameView = new FrameView($('view'));
const overlay = new Overlay($('overlay'));
const statusBar = new StatusBar($('status'));
const pickPanel = new PickPanel($('pick-panel'));
const help = new HelpDialog($('help'));
const hashWriter = new HashWriter();
const triad = new OrientationTriad(document.querySelector('main.view'));
const legend = new Legend($('legend'));

let datasets = [];
let state = null; // {dataset, camera, iso, degree, detail, roots, precision, orbit, clip, crop, ...}; null until datasets arrive
let gestureTimer = null;
let lastPick = null;
let copiedLink = '';
let pendingOpen = ''; // an uploaded dataset to open once the server lists it
const frameLog = []; // the last frames shown, with their timings: the overlay's raw data, for tests

const currentDataset = () => datasets.find((d) => d.name === state?.dataset);
const orientations = new WeakMap(); // listing → checked orientation or null
function orientationOf(d) {
  if (d && !orientations.has(d)) orientations.set(d, validOrientation(d.orientation));
  return d ? orientations.get(d) : null;
}
const Z_UP = [0, 0, 1];
/** The view buttons (and keys 1–6) as index.html has them: the axis views of unoriented datasets. */
const AXIS_SLOTS = [...document.querySelectorAll('[data-slot]')].map((b) => ({ name: b.dataset.view, label: b.textContent, title: b.title }));
const aspect = () => frameView.pixelSize.width / frameView.pixelSize.height;

/** Level 0, or auto within an error budget (px). */
const detailBody = (d) => (d === 'exact' ? { level: 0 } : { level: 'auto', lod_pixels: d === 'fastest' ? d : +d });

/** The view a URL asks for, completed with the defaults of its dataset (or of the first one listed). */
function stateFrom(wanted) {
  const d = datasets.find((x) => x.name === wanted.dataset) || datasets[0];
  const sameDataset = d.name === wanted.dataset;
  return {
    dataset: d.name,
    camera: sameDataset && wanted.camera ? wanted.camera : defaultCamera(d.extent, aspect(), 40, orientationOf(d)),
    iso: sameDataset && wanted.iso && wanted.iso.length ? wanted.iso : [defaultSurface(d)],
    degree: wanted.degree ?? 3,
    detail: wanted.detail ?? '0.5',
    roots: wanted.roots ?? 'bernstein',
    precision: wanted.precision ?? 'float',
    orbit: wanted.orbit ?? 'turntable',
    // In this dataset's world units: another dataset starts without them.
    clip: (sameDataset && wanted.clip) || [], crop: (sameDataset && wanted.crop) || null, ruler: (sameDataset && wanted.ruler) || null,
    inside: wanted.inside ?? 'above', colorBy: wanted.colorBy ?? 'fixed', colormap: wanted.colormap ?? '', colorRange: wanted.colorRange ?? null,
    second: wanted.second ?? '',
  };
}

function renderBody() {
  const { width, height } = frameView.pixelSize;
  const { camera } = state;
  return {
    dataset: state.dataset,
    camera: { eye: camera.eye, target: camera.target, up: camera.up, fovy: camera.fovy },
    iso: state.iso.map(({ value, color, opacity }) => ({ value, color, opacity })),
    width, height, degree: state.degree, ...detailBody(state.detail), roots: state.roots, precision: state.precision,
    ...lookBody(state),
  };
}

function requestFrame({ interactive = false, eventAt = performance.now(), force = false } = {}) {
  if (!state) return;
  colourable();
  // A session on another dataset reconnects first, naming this one (a proxy routes by it); the view is asked
  // for again once the new session lists its datasets.
  connection.setDataset(state.dataset);
  pacer.request(renderBody(), { quality: interactive ? 'interactive' : 'still', eventAt, force });
  hashWriter.update(state);
  triad.update(state.camera, orientationOf(currentDataset()));
  drawMarks();
}

/** The server refuses curvature at degree 1 (linear drops back to fixed colours) and a second dataset on another
 *  grid (one an old link names may be gone or changed: fixed colours too). */
function colourable() {
  if (state.degree === 1 && state.colorBy.includes('curv')) state.colorBy = 'fixed';
  if (state.colorBy === 'second_dataset' && !sameGrid(datasets, currentDataset()).some((d) => d.name === state.second)) state.colorBy = 'fixed';
}

/** Plane handles and ruler, projected with the camera asked for last. */
function drawMarks() {
  clipPlanes.draw(state.camera);
  ruler.draw(state.camera);
}

/** Another dataset, keeping what is not in its world units; false when it is not listed. */
function openDataset(name) {
  if (!datasets.some((d) => d.name === name)) return false;
  state = stateFrom({ ...state, dataset: name, camera: null, iso: null });
  pickPanel.element.hidden = true;
  return true;
}

/** Controls, view buttons and help for the state's dataset. */
function renderControls() {
  colourable();
  controls.render();
  clipPlanes.render();
  look.render();
  const anatomical = !!orientationOf(currentDataset());
  const slots = anatomical ? ANATOMICAL_VIEWS.map((v, i) => ({ ...v, title: `${v.title} (${i + 1})` })) : AXIS_SLOTS;
  document.querySelectorAll('[data-slot]').forEach((b) => {
    const v = slots[Number(b.dataset.slot)];
    b.dataset.view = v.name;
    b.textContent = v.label;
    b.title = v.title;
  });
  help.setAnatomical(anatomical);
}

const host = {
  state: () => state,
  dataset: currentDataset,
  datasets: () => datasets,
  extent: () => currentDataset()?.extent || [1, 1, 1],
  orientation: () => orientationOf(currentDataset()),
  /** The turntable's vertical: a patient scan's superior axis, else z. */
  vertical: () => (host.orientation() ? superiorAxis(host.orientation()) : Z_UP),
  mode: () => state?.orbit || 'turntable',
  camera: () => state.camera,
  update(change, { interactive = false, eventAt } = {}) {
    if (!state) return;
    change(state);
    requestFrame({ interactive, eventAt });
  },
  setCamera(camera, eventAt) {
    if (!state) return;
    state.camera = camera;
    requestFrame({ interactive: true, eventAt });
  },
  endInteraction: () => pacer.endInteraction(),
  selectDataset(name) {
    if (!state || !openDataset(name)) return;
    renderControls();
    requestFrame();
  },
  pick(x, y, boxWidth, boxHeight) {
    if (!pacer.lastSent) return;
    const pixel = PickPanel.requestPixel(x, y, boxWidth, boxHeight, pacer.lastSent.body);
    if (connection.send({ type: 'pick', id: pacer.nextId++, ...pixel })) pickPanel.pending();
  },
};

const controls = new Controls(host);
const clipPlanes = new ClipPlanes(host, $('marks'));
const look = new LookControls(host);
const ruler = new Ruler(host, $('marks'), $('measure'));
new CameraInput($('view'), host);

/** Keyboard moves (and resizes) behave like a short drag: interactive frames, a still once they rest. */
function restSoon() {
  clearTimeout(gestureTimer);
  gestureTimer = setTimeout(() => pacer.endInteraction(), GESTURE_IDLE_MS);
}
function keyboardCamera(camera) {
  host.setCamera(camera, performance.now());
  restSoon();
}

function setView(camera) {
  if (!state) return;
  state.camera = camera;
  requestFrame();
}

/** A save's failure in the status bar: the server's refusal, or what went wrong in the page. */
const failed = (what) => (err) => (err.serverError ? statusBar.serverError(err.serverError, what) : statusBar.message('error', `${what} failed: ${err.message}`));

const actions = {
  orbit: (yaw, pitch) => state && keyboardCamera(orbitTurntable(state.camera, yaw, pitch, host.vertical())),
  pan: (dx, dy) => state && keyboardCamera(pan(state.camera, dx, dy, $('view').clientHeight)),
  zoom: (factor) => state && keyboardCamera(zoom(state.camera, factor, host.extent())),
  reset: () => state && setView(defaultCamera(host.extent(), aspect(), state.camera.fovy, host.orientation())),
  /** slot 0..5: +X … −Z, or for a patient scan Anterior, Posterior, Left, Right, Superior, Inferior. */
  axis(slot) {
    if (!state) return;
    const o = host.orientation();
    setView(o ? anatomicalView(host.extent(), o, ANATOMICAL_VIEWS[slot].name, aspect(), state.camera.fovy)
      : axisView(host.extent(), AXIS_SLOTS[slot].name, aspect(), state.camera.fovy));
  },
  toggleOrbit: () => state && host.update((s) => { s.orbit = s.orbit === 'arcball' ? 'turntable' : 'arcball'; $('orbit').value = s.orbit; }),
  help: () => help.toggle(),
  measure: () => ruler.toggle(),
  async copyLink() {
    if (!state) return;
    hashWriter.update(state);
    hashWriter.flush();
    copiedLink = location.href;
    try {
      await navigator.clipboard.writeText(copiedLink);
      statusBar.message('ok', 'Link to this view copied.');
    } catch {
      // No clipboard permission (plain http on another host, some browsers): show the link to copy by hand.
      statusBar.message('warn', `Copy this link: ${copiedLink}`, 15000);
    }
  },
  async saveFrame() {
    if (!state) return;
    const still = frameView.lastStill;
    const upToDate = still && pacer.lastSent && still.header.id === pacer.lastSent.id && !pacer.queued && !pacer.inFlight;
    await saveFrame({ baseUrl: location.href, token, request: renderBody(), currentStillJpeg: upToDate ? still.jpeg : null, format: $('frame-format').value })
      .catch(failed('Save frame'));
  },
  async saveDepth() {
    if (!state) return;
    statusBar.message('ok', 'Rendering the depth map…');
    await saveDepth({ baseUrl: location.href, token, request: renderBody() })
      .then(() => statusBar.message('ok', 'Depth map saved (.npy, float32, +inf where nothing was hit).'), failed('Save depth'));
  },
};
installShortcuts(actions);

document.querySelectorAll('[data-slot]').forEach((b) => b.addEventListener('click', () => actions.axis(Number(b.dataset.slot))));
$('reset-view').addEventListener('click', actions.reset);
$('copy-link').addEventListener('click', actions.copyLink);
$('save-frame').addEventListener('click', actions.saveFrame);
$('save-depth').addEventListener('click', actions.saveDepth);
$('help-button').addEventListener('click', actions.help);

connection.addEventListener('state', (e) => {
  const { state: s, text } = e.detail;
  statusBar.connection(s === 'open' ? 'ok' : s === 'refused' ? 'error' : 'warn', text);
});
const uploader = new Uploader({
  baseUrl: location.href,
  status: statusBar,
  opened(info) {
    // Opened once the server lists it.
    pendingOpen = info.name;
    connection.send({ type: 'datasets', id: pacer.nextId++ });
  },
});

connection.addEventListener('open', (e) => {
  pacer.stillDelayMs = e.detail.still_delay_ms ?? 150;
  uploader.configure(e.detail.uploads);
  connection.send({ type: 'datasets', id: pacer.nextId++ });
});
connection.addEventListener('close', () => pacer.reset());
connection.addEventListener('message', (e) => {
  const m = e.detail;
  if (m.type === 'datasets') {
    datasets = m.datasets || [];
    if (!datasets.length) return statusBar.connection('error', 'The server has no datasets to show.');
    controls.setDatasets(datasets);
    if (!state || !currentDataset()) state = stateFrom(state || decodeViewState(location.hash));
    if (pendingOpen && openDataset(pendingOpen)) pendingOpen = '';
    renderControls();
    // After a reconnect this is the view we had; the server has forgotten our session. Asked as interactive
    // so a quick low-resolution picture comes first; the server follows it with the full still by itself.
    requestFrame({ interactive: true, force: true });
  } else if (m.type === 'pick') {
    lastPick = m;
    ruler.add(m);
    const second = datasets.find((d) => d.name === pacer.lastSent?.body.second_dataset);
    pickPanel.show(m, state ? state.iso.length : 1, ruler.lines(), lengthUnit(currentDataset()), second);
  } else if (m.type === 'error') {
    statusBar.serverError(m, m.code === 'busy' ? 'Server busy, retrying' : 'Request refused');
    if (pacer.inFlight && m.id === pacer.inFlight.id) {
      pacer.answered(m.id);
      if (m.code === 'busy') setTimeout(() => requestFrame({ force: true }), BUSY_RETRY_MS);
    }
  }
});
connection.addEventListener('frame', (e) => {
  const { header, jpeg } = e.detail;
  pacer.noteFrame(header.id, header.quality);
  pacer.answered(header.id, header.quality);
  frameView.show(header, jpeg).catch((err) => statusBar.message('error', `Could not decode a frame: ${err.message}`));
});
frameView.addEventListener('frame', (e) => {
  const { header, bytes, shownAt } = e.detail;
  const sent = pacer.sentLog.get(header.id);
  overlay.frameShown(header, bytes, shownAt, sent);
  legend.show(header.legend, { value: currentDataset()?.unit || '', length: lengthUnit(currentDataset()), second: datasets.find((d) => d.name === state.second) });
  frameLog.push({ id: header.id, quality: header.quality, ratio: header.ratio, renderMs: header.render_ms, shownAt,
    sentAt: sent?.sentAt, eventAt: sent?.eventAt, firstEventAt: sent?.firstEventAt, requestQuality: sent?.quality });
  if (frameLog.length > 1000) frameLog.shift();
});
frameView.addEventListener('resize', () => {
  if (!state) return;
  requestFrame({ interactive: true });
  restSoon();
});
addEventListener('hashchange', () => {
  // Only a hash the user typed or pasted: our own writes go through replaceState and fire no event.
  if (!datasets.length || !hashWriter.isForeign()) return;
  hashWriter.accept();
  state = stateFrom(decodeViewState(location.hash));
  renderControls();
  requestFrame();
});

connection.connect();

// For tests and the curious (read-only use): the live state and numbers.
window.isowave = {
  get state() { return state; },
  get datasets() { return datasets; },
  get lastPick() { return lastPick; },
  get copiedLink() { return copiedLink; },
  get connected() { return connection.isOpen; },
  get instance() { return connection.instance; },
  get triad() { return triad.labels; },
  get uploading() { return uploader.busy; },
  get legend() { return legend.last; },
  stats: overlay.stats,
  frameLog,
  pacer,
  frameView,
};
