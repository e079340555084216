// Patient scans in the page against a real `isowave serve`: the anterior default view, the anatomical view
// buttons, the orientation triad, the turntable about the superior axis, the URL state, and the CT presets.
//
// The oriented volume is a NIfTI written here whose qform/sform permutes the axes (index i grows superior, j to
// the patient's left, k posterior), so nothing passes by treating model z as up. It is a ball with three bumps
// of different reach: towards the patient's left (17 voxels from the centre), superior (14) and anterior (11.5);
// right, posterior and inferior reach 9. Which screen side reaches furthest, and which second, tells from the
// picture alone where the eye is and which way is up — the labels are checked against that, not against the
// page's own arithmetic.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { mkdtemp, rm } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import * as h from './harness.js';
import { ballsField, writeNifti, writeCtSeries } from './volumes.js';

const VIEWPORT = { width: 780, height: 540 };
const DIMS = [40, 40, 40];
const C = 19.5;
const BALLS = [
  { centre: [C, C, C], radius: 9 },
  { centre: [C, C + 12, C], radius: 5 }, // left: +j
  { centre: [C + 10.5, C, C], radius: 3.5 }, // superior: +i
  { centre: [C, C, C - 9], radius: 2.5 }, // anterior: −k (k grows posterior)
];
const REACH = { L: 17, S: 14, A: 11.5, R: 9, P: 9, I: 9 };
// RAS columns of index i, j, k: i → S (0,0,1), j → L (−1,0,0), k → P (0,−1,0). A rotation (det +1).
const RAS = [[0, -1, 0], [0, 0, -1], [1, 0, 0]];
const LPS_AXES = [[0, 0, 1], [1, 0, 0], [0, 1, 0]];

/** For each anatomical view: the patient direction at each screen side, and the label facing the viewer. */
const VIEWS = {
  Anterior: { right: 'L', left: 'R', up: 'S', down: 'I', facing: 'A' },
  Posterior: { right: 'R', left: 'L', up: 'S', down: 'I', facing: 'P' },
  Left: { right: 'P', left: 'A', up: 'S', down: 'I', facing: 'L' },
  Right: { right: 'A', left: 'P', up: 'S', down: 'I', facing: 'R' },
  Superior: { right: 'R', left: 'L', up: 'A', down: 'P', facing: 'S' },
  Inferior: { right: 'L', left: 'R', up: 'A', down: 'P', facing: 'I' },
};
const OPPOSITE = { L: 'R', R: 'L', A: 'P', P: 'A', S: 'I', I: 'S' };

const withServer = h.withServerAndBrowser;

async function patientVolume() {
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-patient-'));
  const file = await writeNifti(path.join(dir, 'patient.nii'), DIMS, [1, 1, 1], ballsField(DIMS, BALLS), RAS);
  return { dir, file, cleanup: () => rm(dir, { recursive: true, force: true }) };
}

/** Each label's centre relative to the triad's centre, CSS px, y down; null when hidden. */
const triadPositions = (page) => page.evaluate(() => {
  const box = document.querySelector('#triad svg').getBoundingClientRect();
  const cx = box.left + box.width / 2, cy = box.top + box.height / 2;
  const out = {};
  for (const t of document.querySelectorAll('#triad .triad-label')) {
    const shown = getComputedStyle(t.parentNode).display !== 'none' && !document.getElementById('triad').hidden;
    const r = t.getBoundingClientRect();
    out[t.dataset.letter] = shown ? { x: r.left + r.width / 2 - cx, y: r.top + r.height / 2 - cy } : null;
  }
  return out;
});

/** The triad shows `view`: its side labels at the screen sides, the facing one in the middle, the one behind it hidden. */
function assertTriad(pos, view, what) {
  const near = (v) => Math.abs(v) < 6;
  const msg = (l) => `${what}: label ${l} at ${JSON.stringify(pos[l])} (all: ${JSON.stringify(pos)})`;
  for (const l of Object.keys(pos)) if (l !== OPPOSITE[view.facing]) assert.ok(pos[l], msg(l) + ' should be shown');
  assert.ok(pos[view.right].x > 30 && near(pos[view.right].y), msg(view.right) + ' should be on the right');
  assert.ok(pos[view.left].x < -30 && near(pos[view.left].y), msg(view.left) + ' should be on the left');
  assert.ok(pos[view.up].y < -30 && near(pos[view.up].x), msg(view.up) + ' should be at the top');
  assert.ok(pos[view.down].y > 30 && near(pos[view.down].x), msg(view.down) + ' should be at the bottom');
  assert.ok(near(pos[view.facing].x) && near(pos[view.facing].y), msg(view.facing) + ' should face the viewer, in the middle');
  assert.equal(pos[OPPOSITE[view.facing]], null, `${what}: label ${OPPOSITE[view.facing]} points away and should be hidden`);
}

/**
 * What the canvas shows, measured in the page (the pixels stay there): the surface is what differs clearly from
 * the background, the corner's colour. reach: how far it extends from the image centre towards each side (px);
 * centroid: its centre of mass relative to the image centre in shares of the width (y up); share: of all pixels.
 */
const surfaceStats = (page) => page.evaluate(() => {
  const c = document.getElementById('view');
  const { width, height, data } = c.getContext('2d').getImageData(0, 0, c.width, c.height);
  const fg = (x, y) => {
    const i = (y * width + x) * 4;
    return Math.abs(data[i] - data[0]) + Math.abs(data[i + 1] - data[1]) + Math.abs(data[i + 2] - data[2]) > 40;
  };
  let sx = 0, sy = 0, n = 0;
  for (let y = 0; y < height; y++) for (let x = 0; x < width; x++) if (fg(x, y)) { sx += x; sy += y; n++; }
  const cx = Math.floor(width / 2), cy = Math.floor(height / 2);
  const along = (dx, dy) => {
    let far = 0;
    for (let s = 0, x = cx, y = cy; x >= 0 && y >= 0 && x < width && y < height; s++, x += dx, y += dy) if (fg(x, y)) far = s;
    return far;
  };
  return {
    reach: { right: along(1, 0), left: along(-1, 0), up: along(0, -1), down: along(0, 1) },
    centroid: n ? { x: (sx / n - width / 2) / width, y: (height / 2 - sy / n) / width } : null,
    share: n / (width * height),
  };
});

/** The picture shows `view`: the furthest-reaching side is the expected bump's, the second too. */
function assertPicture(r, view, what) {
  assert.ok(Math.min(r.right, r.left, r.up, r.down) > 20, `${what}: the ball covers the centre of the view (${JSON.stringify(r)})`);
  const sides = ['right', 'left', 'up', 'down'];
  const byMeasure = [...sides].sort((a, b) => r[b] - r[a]);
  const byExpected = [...sides].sort((a, b) => REACH[view[b]] - REACH[view[a]]);
  assert.deepEqual(byMeasure.slice(0, 2), byExpected.slice(0, 2),
    `${what}: the sides reaching furthest should be ${byExpected.slice(0, 2)} (patient ${byExpected.slice(0, 2).map((s) => view[s])}), measured px ${JSON.stringify(r)}`);
}

const hashParam = async (page, key) => new URLSearchParams((await page.evaluate(() => location.hash)).slice(1)).get(key);
const camera = (page) => page.evaluate(() => window.isowave.state.camera);
const sub = (a, b) => a.map((x, i) => x - b[i]);
const norm = (a) => { const n = Math.hypot(...a); return a.map((x) => x / n); };
const dot = (a, b) => a.reduce((s, x, i) => s + x * b[i], 0);

test('a patient scan opens on its anterior view; the anatomical views and the triad agree with the picture', async () => {
  const vol = await patientVolume();
  try {
    await withServer('patient-views', ['--dataset', `patient=${vol.file},preload=3`, ...h.SPHERE], async ({ server, browser }) => {
      const listing = (await (await fetch(`${server.url}api/datasets`)).json()).datasets.find((d) => d.name === 'patient');
      assert.ok(listing.orientation, `the server reports the NIfTI's orientation (listing: ${JSON.stringify(listing).slice(0, 300)})`);
      listing.orientation.axes.forEach((a, n) => a.forEach((x, c) => assert.ok(Math.abs(x - LPS_AXES[n][c]) < 1e-5, `axes[${n}] = ${a}, made as ${LPS_AXES[n]}`)));

      const page = await h.openPage(browser, `${server.url}#dataset=patient`, VIEWPORT);
      await h.waitSettled(page);
      // The default camera: on the anterior side (model −k), superior (model +i) up.
      const cam = await camera(page);
      const toEye = norm(sub(cam.eye, cam.target));
      assert.ok(dot(toEye, [0, 0, -1]) > 0.999, `the default eye is anterior of the centre (direction ${toEye})`);
      assert.ok(dot(norm(cam.up), [1, 0, 0]) > 0.999, `superior is up (up ${cam.up})`);
      assertPicture((await surfaceStats(page)).reach, VIEWS.Anterior, 'default view');
      assertTriad(await triadPositions(page), VIEWS.Anterior, 'default view');
      assert.match(await page.locator('#triad svg').getAttribute('aria-label'), /screen right left \(L\), screen up superior \(S\), towards you anterior \(A\)/);
      assert.deepEqual(await page.locator('[aria-label="Axis views"] button').allInnerTexts(), Object.keys(VIEWS));
      await h.screenshot(page, 'patient-default');

      for (const [name, view] of Object.entries(VIEWS)) {
        await page.getByRole('button', { name, exact: true }).click();
        await h.waitSettled(page);
        assertPicture((await surfaceStats(page)).reach, view, `${name} view`);
        assertTriad(await triadPositions(page), view, `${name} view`);
        await h.screenshot(page, `patient-${name.toLowerCase()}`);
      }
      // Keys 1–6 are the same views: 3 is Left.
      await page.locator('#view').focus();
      await page.keyboard.press('3');
      await h.waitSettled(page);
      assertTriad(await triadPositions(page), VIEWS.Left, 'key 3');

      // A dataset without orientation: axis views, no triad, the three-quarter default as before.
      await page.locator('#dataset').selectOption('sphere');
      await h.waitSettled(page);
      assert.deepEqual(await page.locator('[aria-label="Axis views"] button').allInnerTexts(), ['+X', '−X', '+Y', '−Y', '+Z', '−Z']);
      assert.equal(await page.locator('#triad').isHidden(), true, 'no triad for a volume without orientation');
      const plain = await camera(page);
      const d = norm(sub(plain.eye, plain.target));
      assert.ok(dot(d, norm([0.62, 0.78, 0.4])) > 0.999 && plain.up.join() === '0,0,1', `the unoriented default view is unchanged (${d}, up ${plain.up})`);
      assert.deepEqual(page.consoleErrors, []);
    });
  } finally {
    await vol.cleanup();
  }
});

test('the turntable turns about the superior axis, and a copied link restores the view and its triad', async () => {
  const vol = await patientVolume();
  try {
    await withServer('patient-turntable', ['--dataset', `patient=${vol.file},preload=3`], async ({ browser, server }) => {
      const page = await h.openPage(browser, server.url, VIEWPORT);
      await h.waitSettled(page);
      const before = await camera(page);
      const b = await page.locator('#view').boundingBox();
      await page.mouse.move(b.x + b.width / 2, b.y + b.height / 2);
      await page.mouse.down();
      for (let i = 1; i <= 12; i++) { await page.mouse.move(b.x + b.width / 2 + 12 * i, b.y + b.height / 2); await new Promise((r) => setTimeout(r, 16)); }
      await page.mouse.up();
      await h.waitSettled(page);
      const after = await camera(page);
      const superior = [1, 0, 0];
      const turned = Math.acos(dot(norm(sub(before.eye, before.target)), norm(sub(after.eye, after.target))));
      assert.ok(turned > 0.5, `a 144 px drag turns the view (by ${turned.toFixed(2)} rad)`);
      assert.ok(Math.abs(dot(norm(sub(after.eye, after.target)), superior)) < 1e-6, 'a level drag keeps the eye level: it turns about the superior axis');
      assert.ok(dot(norm(after.up), superior) > 0.999, `superior stays up (up ${after.up})`);
      const pos = await triadPositions(page);
      assert.ok(pos.S.y < -30 && Math.abs(pos.S.x) < 6, `S stays straight up on screen (${JSON.stringify(pos.S)})`);
      assert.ok(pos.L.x < 30, `L has turned away from the right edge (${JSON.stringify(pos.L)})`);
      assert.equal(await page.locator('#orbit option[value=turntable]').innerText(), 'turntable (superior up)');

      await page.getByRole('button', { name: 'Copy link' }).click();
      const link = await h.waitFor('the copied link', () => page.evaluate(() => window.isowave.copiedLink), 3000);
      const page2 = await h.openPage(browser, link, VIEWPORT);
      await h.waitSettled(page2);
      const restored = await camera(page2);
      for (let i = 0; i < 3; i++) assert.ok(Math.abs(restored.eye[i] - after.eye[i]) < 1e-3 && Math.abs(restored.up[i] - after.up[i]) < 1e-3, 'the link restores the camera');
      const pos2 = await triadPositions(page2);
      for (const l of Object.keys(pos)) {
        assert.ok((pos[l] === null) === (pos2[l] === null) && (!pos[l] || Math.hypot(pos[l].x - pos2[l].x, pos[l].y - pos2[l].y) < 1), `label ${l} where it was (${JSON.stringify(pos[l])} vs ${JSON.stringify(pos2[l])})`);
      }
      const d = h.meanAbsDiff(await h.canvasPixels(page), await h.canvasPixels(page2));
      assert.ok(d < 3, `the reopened view matches (mean abs diff ${d.toFixed(2)})`);
      assert.deepEqual(page.consoleErrors, []);
      assert.deepEqual(page2.consoleErrors, []);
    });
  } finally {
    await vol.cleanup();
  }
});

test('the CT presets set skin and bone isovalues in HU, and the slider still moves them', async () => {
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-ct-'));
  try {
    const ct = await writeCtSeries(path.join(dir, 'series'));
    await withServer('ct-presets', ['--dataset', `ct=${path.join(dir, 'series')},preload=3`, ...h.SPHERE], async ({ browser, server }) => {
      const page = await h.openPage(browser, `${server.url}#dataset=ct`, VIEWPORT);
      await h.waitSettled(page);
      const listing = await page.evaluate(() => window.isowave.datasets.find((d) => d.name === 'ct'));
      assert.equal(listing.unit, 'HU', 'the series is in HU');
      assert.equal(listing.modality, 'CT');
      assert.match(await page.locator('#dataset-info').innerText(), /CT/);
      const presets = page.getByRole('group', { name: 'CT presets' });
      assert.equal(await presets.isVisible(), true, 'presets are offered for a HU dataset');

      await presets.getByRole('button', { name: 'Skin', exact: true }).click();
      await h.waitSettled(page);
      assert.deepEqual(await page.evaluate(() => window.isowave.state.iso.map((i) => i.value)), [-500]);
      assert.equal(await page.locator('.iso .value-number').first().inputValue(), '-500', 'the number field shows the preset');
      const skin = await surfaceStats(page);
      await presets.getByRole('button', { name: 'Bone', exact: true }).click();
      await h.waitSettled(page);
      assert.deepEqual(await page.evaluate(() => window.isowave.state.iso.map((i) => i.value)), [300]);
      const bone = await surfaceStats(page);
      // Radii 10 mm and 4 mm: the skin's silhouette is several times the bone's.
      const s = skin.share, bo = bone.share;
      assert.ok(bo > 0.003 && s > 3 * bo, `skin covers ${(s * 100).toFixed(1)}% of the view, bone ${(bo * 100).toFixed(1)}%`);
      // The bone lies towards the patient's left: on screen right in the anterior default view.
      const c = bone.centroid;
      assert.ok(c.x > 0.04 && Math.abs(c.y) < 0.02, `the bone is right of the centre in the anterior view (centroid ${JSON.stringify(c)}; made at ${JSON.stringify(ct.bone)})`);
      await h.screenshot(page, 'ct-bone');
      await presets.getByRole('button', { name: 'Skin + bone' }).click();
      await h.waitSettled(page);
      assert.deepEqual(await page.evaluate(() => window.isowave.state.iso.map((i) => [i.value, i.opacity])), [[-500, 0.35], [300, 1]]);
      await h.waitFor('both preset surfaces in the URL hash', async () => /^-500:[0-9a-f]{6}:0\.35;300:[0-9a-f]{6}:1$/.test(await hashParam(page, 'iso')), 3000);
      await h.screenshot(page, 'ct-skin-bone');

      // The slider works as before on the preset's surface.
      const slider = page.locator('.iso .value-slider').first();
      await slider.focus();
      for (let i = 0; i < 10; i++) await page.keyboard.press('ArrowRight');
      await h.waitFor('the skin isovalue to rise off -500', () => page.evaluate(() => window.isowave.state.iso[0].value > -500));

      // No presets for a dataset that is not in HU.
      await page.locator('#dataset').selectOption('sphere');
      await h.waitSettled(page);
      assert.equal(await presets.isHidden(), true, 'no CT presets for the sphere');
      assert.deepEqual(page.consoleErrors, []);
    });
  } finally {
    await rm(dir, { recursive: true, force: true });
  }
});
