// Looking inside and measuring (issue 21) in the page, against a real `isowave serve` on the CT head phantom of
// make_ct_series.py (a 10 mm ball of soft tissue, +40 HU, in air, holding a 4 mm bone ball, +1000 HU, 6 mm towards
// the patient's left; index i grows to the left, j posterior, k superior; 1 mm spacing). The default view of a
// patient scan looks at the face: screen right is the patient's left (+i), up is superior (+k), the eye is on
// the anterior (−j) side.
//
// (1) and (2) need the renderer's clip planes and caps: against a server that ignores the new render fields the
// request checks pass and the picture checks fail.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { mkdtemp, rm } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import * as h from './harness.js';
import { writeCtSeries } from './volumes.js';
import { mapColor } from '../../web/js/legend.js';

const VIEWPORT = { width: 780, height: 540 };
// On the cut through the head's centre across the view (y = 15.5; world = index, 1 mm spacing): the bone ball's
// centre, and soft tissue as far to the other side (12 mm from the bone: clear of its blurred edge), alike lit.
const BONE = [21.5, 15.5, 15.5];
const SOFT = [9.5, 15.5, 15.5];
const SOFT_HU = 40, BONE_HU = 1000;
let dir, args;

before(async () => {
  dir = await mkdtemp(path.join(tmpdir(), 'isowave-look-'));
  await writeCtSeries(path.join(dir, 'series'));
  args = ['--dataset', `ct=${path.join(dir, 'series')},preload=3`];
});
after(() => rm(dir, { recursive: true, force: true }));

/** A page on the CT head with the skin surface (−500 HU, opaque), settled. */
async function withHead(name, body) {
  await h.withServerAndBrowser(name, args, async ({ server, browser }) => {
    const page = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(page);
    await page.getByRole('button', { name: 'Skin', exact: true }).click();
    await h.waitFor('the skin preset', () => page.evaluate(() => window.isowave.pacer.lastSent.body.iso[0].value === -500));
    await h.waitSettled(page);
    await body({ page, server, browser });
  });
}

const sent = (page) => page.evaluate(() => window.isowave.pacer.lastSent.body);

/** Mean [r, g, b] of the canvas over a (2r+1)² patch around world point p, projected with the page's camera. */
const patchAt = (page, p, r = 3) => page.evaluate(async ({ p, r }) => {
  const { project } = await import('./js/camera.js');
  const c = document.getElementById('view');
  const [x, y] = project(window.isowave.state.camera, p, c.width, c.height).map(Math.round);
  const d = c.getContext('2d').getImageData(x - r, y - r, 2 * r + 1, 2 * r + 1).data;
  const sum = [0, 0, 0];
  for (let i = 0; i < d.length; i += 4) for (let k = 0; k < 3; k++) sum[k] += d[i + k];
  return sum.map((s) => s / (d.length / 4));
}, { p, r });

/** A colour less its grey part: its hue and saturation. The headlight's diffuse term scales a colour and its
 *  specular term adds white, so this is what a lit cap keeps of its map colour, up to a positive factor. */
const chromaVector = (rgb) => { const m = (rgb[0] + rgb[1] + rgb[2]) / 3; return rgb.map((c) => c - m); };
const chroma = (rgb) => Math.hypot(...chromaVector(rgb));

/** The t in [0, 1] whose map colour has the hue of `rgb` (the largest cosine between their chroma vectors). */
function nearestT(map, rgb) {
  const u = chromaVector(rgb);
  let best = 0, bestCos = -2;
  for (let i = 0; i <= 200; i++) {
    const c = chromaVector(mapColor(map, i / 200));
    const cos = (c[0] * u[0] + c[1] * u[1] + c[2] * u[2]) / (Math.hypot(...c) * Math.hypot(...u) || 1);
    if (cos > bestCos) { bestCos = cos; best = i / 200; }
  }
  return best;
}

async function dragBy(page, from, dx, dy, steps = 10) {
  await page.mouse.move(from.x, from.y);
  await page.mouse.down();
  for (let i = 1; i <= steps; i++) {
    await page.mouse.move(from.x + (dx * i) / steps, from.y + (dy * i) / steps);
    await new Promise((r) => setTimeout(r, 20));
  }
  await page.mouse.up();
}

test('a clip plane dragged through the head by its handle changes the picture, and the request carries it', async () => {
  await withHead('look-clip-drag', async ({ page }) => {
    const unclipped = await h.canvasPixels(page);
    await page.getByRole('button', { name: '+ x', exact: true }).click();
    await h.waitSettled(page);
    assert.deepEqual((await sent(page)).clip, [{ normal: [1, 0, 0], offset: 15.5, cap: true }], 'a plane across x through the centre, keeping x ≤ 15.5');
    const atCentre = await h.canvasPixels(page);
    // The handle sits on the plane at the box centre (the middle of the view); its normal points at screen right.
    const handle = await page.locator('#marks .handle').boundingBox();
    assert.ok(handle, 'the plane has a handle on the view');
    await dragBy(page, { x: handle.x + handle.width / 2, y: handle.y + handle.height / 2 }, -60, 0);
    await h.waitSettled(page);
    const moved = (await sent(page)).clip;
    assert.equal(moved.length, 1);
    assert.deepEqual(moved[0].normal, [1, 0, 0]);
    assert.ok(moved[0].offset < 12, `dragging the handle 60 px left moves the plane to smaller x (offset ${moved[0].offset})`);
    const shown = Number(await page.locator('.plane output').innerText());
    assert.ok(Math.abs(shown - moved[0].offset) < 0.01, `the list shows the plane where the drag left it (${shown} vs ${moved[0].offset})`);
    await h.waitFor('the plane in the URL', async () => /clip=1,0,0,/.test(await page.evaluate(() => location.hash)), 3000);
    const afterDrag = await h.canvasPixels(page);
    await h.screenshot(page, 'look-clip-drag');
    const d1 = h.meanAbsDiff(unclipped, afterDrag), d2 = h.meanAbsDiff(atCentre, afterDrag);
    assert.ok(d1 > 3, `the clipped head differs from the whole head (mean abs diff ${d1.toFixed(2)})`);
    assert.ok(d2 > 1.5, `moving the plane through the head changes the picture (mean abs diff ${d2.toFixed(2)})`);
    assert.deepEqual(page.consoleErrors, []);
  });
});

test('the cap of a cut shows the field value, not the surface colour', async () => {
  await withHead('look-cap', async ({ page }) => {
    // The uncut head is skin, the preset's warm colour (red well above blue); seen 30° off its front, out of the
    // headlight's highlight (which adds white).
    const skin = await patchAt(page, [20.5, 15.5 - 10 * Math.cos(Math.PI / 6), 15.5]);
    assert.ok(skin[0] - skin[2] > 25 && chroma(skin) > 25, `the uncut head shows the skin colour (rgb ${skin.map(Math.round)})`);
    // A plane across the view through the centre: the near (anterior) half is cut away, the cut faces the eye.
    await page.getByRole('button', { name: '+ view', exact: true }).click();
    await h.waitSettled(page);
    const plane = (await sent(page)).clip[0];
    assert.ok(Math.abs(plane.normal[1] + 1) < 1e-6 && Math.abs(plane.offset + 15.5) < 1e-4, `the plane keeps y ≥ 15.5 (${JSON.stringify(plane)})`);
    const legend = await page.evaluate(() => window.isowave.legend);
    assert.equal(legend.caps, true, `the frame's legend says caps may be drawn (${JSON.stringify(legend)})`);
    assert.equal(legend.cap_colormap, 'grey', 'fixed colours: the caps use the grey ramp');
    const soft = await patchAt(page, SOFT), bone = await patchAt(page, BONE);
    await h.screenshot(page, 'look-cap-grey');
    assert.ok(chroma(soft) < 10 && chroma(bone) < 10, `the cap is grey, not skin coloured (soft tissue ${soft.map(Math.round)}, bone ${bone.map(Math.round)}; skin ${skin.map(Math.round)})`);
    // The grey shows the value: bone brighter than soft tissue by the ramp's step between their values over the
    // legend's range, times the diffuse light (≤ 1; the cap faces the eye, both points nearly alike lit).
    const [lo, hi] = legend.cap_range;
    const ramp = (hu) => mapColor('grey', (hu - lo) / (hi - lo))[0];
    const gain = (bone[0] - soft[0]) / (ramp(BONE_HU) - ramp(SOFT_HU));
    assert.ok(gain > 0.4 && gain < 1.1, `the cap's grey steps from soft tissue to bone as the legend's ramp does (${soft[0].toFixed(0)} → ${bone[0].toFixed(0)}, the ramp ${ramp(SOFT_HU).toFixed(0)} → ${ramp(BONE_HU).toFixed(0)} over ${lo}…${hi}: gain ${gain.toFixed(2)})`);

    // Coloured by value through viridis: the cap's colours are the map's at the tissue's values.
    await page.locator('#color-by').selectOption('value');
    await page.locator('#colormap').selectOption('viridis');
    await h.waitSettled(page);
    assert.equal((await sent(page)).color_by, 'value');
    const byValue = await page.evaluate(() => window.isowave.legend);
    assert.equal(byValue.by, 'value');
    await h.screenshot(page, 'look-cap-viridis');
    const [vlo, vhi] = byValue.cap_range;
    for (const [what, p, hu] of [['soft tissue', SOFT, SOFT_HU], ['bone', BONE, BONE_HU]]) {
      const rgb = await patchAt(page, p);
      const want = Math.max(0, Math.min(1, (hu - vlo) / (vhi - vlo)));
      const got = nearestT('viridis', rgb);
      assert.ok(chroma(rgb) > 15 && Math.abs(got - want) < 0.15, `${what}'s cap colour ${rgb.map(Math.round)} reads as viridis(${got.toFixed(2)}), expected viridis(${want.toFixed(2)}) for ${hu} HU over ${vlo}…${vhi}`);
    }
    assert.equal(await page.locator('#legend').isVisible(), true, 'the legend is shown');
    assert.match(await page.locator('#legend').innerText(), /value \(HU\)/);
    assert.deepEqual(page.consoleErrors, []);
  });
});

test('two picks in measure mode make a ruler with the distance in mm', async () => {
  await withHead('look-ruler', async ({ page }) => {
    const b = await page.locator('#view').boundingBox();
    const clicks = [{ x: b.x + b.width / 2, y: b.y + b.height / 2 }, { x: b.x + b.width / 2 - 45, y: b.y + b.height / 2 + 30 }];
    await page.getByRole('button', { name: 'Measure', exact: true }).click();
    const picks = [];
    for (const c of clicks) {
      const before = await page.evaluate(() => window.isowave.lastPick);
      await page.mouse.click(c.x, c.y);
      const pick = await h.waitFor('a pick answer', () => page.evaluate((old) => {
        const p = window.isowave.lastPick;
        return p && JSON.stringify(p) !== JSON.stringify(old) ? p : null;
      }, before), 5000);
      assert.equal(pick.hit, true, 'the click hits the head');
      picks.push(pick.world);
    }
    const distance = Math.hypot(...picks[0].map((v, i) => v - picks[1][i]));
    assert.ok(distance > 2, `the two points are apart (${distance} mm)`);
    const panel = await page.locator('#pick-panel').innerText();
    const m = /ruler\s+([\d.]+) mm/.exec(panel);
    assert.ok(m, `the pick panel shows the ruler's length in mm:\n${panel}`);
    assert.ok(Math.abs(Number(m[1]) - distance) < 0.01 + 0.001 * distance, `the ruler reads ${m[1]} mm, the picks are ${distance.toFixed(3)} mm apart`);
    assert.match(panel, /normal\s+[-\d.]+, [-\d.]+, [-\d.]+/, 'the readout has the normal');
    // The line is drawn between the points, projected with the camera: its ends are where the clicks were.
    const line = await page.evaluate(() => { const l = document.querySelector('#marks .ruler line'); return l && ['x1', 'y1', 'x2', 'y2'].map((a) => Number(l.getAttribute(a))); });
    assert.ok(line, 'the ruler is drawn');
    for (const [i, c] of clicks.entries()) {
      const dx = line[2 * i] - (c.x - b.x), dy = line[2 * i + 1] - (c.y - b.y);
      assert.ok(Math.hypot(dx, dy) < 3, `ruler end ${i + 1} is drawn at the click (off by ${dx.toFixed(1)}, ${dy.toFixed(1)} px)`);
    }
    assert.match(await page.locator('#marks .ruler text').textContent(), new RegExp(`^${m[1]} mm$`));
    await h.waitFor('the ruler in the URL', async () => /ruler=/.test(await page.evaluate(() => location.hash)), 3000);
    await h.screenshot(page, 'look-ruler');
    assert.deepEqual(page.consoleErrors, []);
  });
});

/** A render body as precise as a link keeps it: numbers at 6 significant digits (the URL has 7), surface colours
 *  in 8 bits (RRGGBB). */
const rounded = (body) => JSON.parse(JSON.stringify(body, (k, v) => {
  if (k === 'color') return v.map((c) => Math.round(c * 255));
  return typeof v === 'number' ? Number(v.toPrecision(6)) : v;
}));

test('reopening the URL restores planes, crop box, colouring and ruler; broken parts are ignored', async () => {
  await withHead('look-restore', async ({ page, browser }) => {
    // The ruler first: the cuts below would leave its points in air.
    await page.getByRole('button', { name: 'Measure', exact: true }).click();
    const b = await page.locator('#view').boundingBox();
    await page.mouse.click(b.x + b.width / 2 - 30, b.y + b.height / 2);
    await h.waitFor('the first ruler point', () => page.evaluate(() => window.isowave.lastPick));
    await page.mouse.click(b.x + b.width / 2 + 10, b.y + b.height / 2 - 20);
    await h.waitFor('the ruler', () => page.evaluate(() => window.isowave.state.ruler));
    await page.getByRole('button', { name: '+ x', exact: true }).click();
    await page.getByRole('slider', { name: 'Position of plane 1' }).fill('11');
    await page.getByRole('button', { name: 'Flip plane 1' }).click();
    await page.getByRole('button', { name: '+ z', exact: true }).click();
    await page.getByRole('checkbox', { name: 'Cap plane 2' }).uncheck();
    await page.locator('#crop-on').check();
    await page.getByRole('slider', { name: 'Crop y min' }).fill('4');
    await page.getByRole('slider', { name: 'Crop z max' }).fill('27');
    await page.locator('#color-by').selectOption('mean_curvature');
    await page.locator('#colormap').selectOption('coolwarm');
    await page.locator('#range-lo').fill('-0.2');
    await page.locator('#range-hi').fill('0.3');
    await page.locator('#range-hi').press('Enter');
    await page.locator('#inside').selectOption('below');
    await h.waitSettled(page);
    const body = await sent(page);
    assert.deepEqual(rounded(body.clip), [{ normal: [-1, 0, 0], offset: -11, cap: true }, { normal: [0, 0, 1], offset: 15.5, cap: false }]);
    assert.deepEqual(rounded(body.crop), { min: [0, 4, 0], max: [31, 31, 27], cap: true });
    assert.deepEqual([body.color_by, body.colormap, body.color_range, body.inside], ['mean_curvature', 'coolwarm', [-0.2, 0.3], 'below']);
    const ruler = await page.evaluate(() => window.isowave.state.ruler);
    await h.waitFor('the URL to hold it all', async () => {
      const hash = await page.evaluate(() => location.hash);
      return ['clip=', 'crop=', 'color=mean_curvature', 'cmap=coolwarm', 'crange=', 'inside=below', 'ruler='].every((k) => hash.includes(k));
    }, 3000);
    const url = await page.evaluate(() => location.href);

    const page2 = await h.openPage(browser, url, VIEWPORT);
    await h.waitSettled(page2);
    const { id: _a, ...before } = body;
    const { id: _b, ...restored } = await sent(page2);
    assert.deepEqual(rounded(restored), rounded(before), 'the reopened page sends the same render request');
    const ruler2 = await page2.evaluate(() => window.isowave.state.ruler);
    for (let i = 0; i < 2; i++) for (let k = 0; k < 3; k++) assert.ok(Math.abs(ruler2[i][k] - ruler[i][k]) < 1e-4, 'the ruler comes back');
    assert.equal(await page2.locator('.plane').count(), 2, 'the plane list shows both planes');
    assert.equal(await page2.locator('#color-by').inputValue(), 'mean_curvature');
    assert.equal(await page2.locator('#crop-on').isChecked(), true);
    assert.equal(await page2.locator('#range-lo').inputValue(), '-0.2');
    assert.ok(await page2.locator('#marks .ruler line').count(), 'the ruler is drawn');
    await h.screenshot(page2, 'look-restore');

    // Broken parts are dropped one by one, silently: a plane with a bad number, a zero normal, an inside-out box,
    // an unknown colouring, a reversed range, a ruler with one point.
    const broken = url.replace(/&clip=[^&]*/, '&clip=1,0,0,x,1;0,0,0,3,1;0,1,0,9,1').replace(/&crop=[^&]*/, '&crop=9,9,9,1,1,1,1')
      .replace(/&color=[^&]*/, '&color=rainbow').replace(/&crange=[^&]*/, '&crange=5,1').replace(/&ruler=[^&]*/, '&ruler=1,2,3');
    const page3 = await h.openPage(browser, broken, VIEWPORT);
    await h.waitSettled(page3);
    const s3 = await page3.evaluate(() => window.isowave.state);
    assert.deepEqual(s3.clip, [{ normal: [0, 1, 0], offset: 9, cap: true }], 'only the well-formed plane is kept');
    assert.deepEqual([s3.crop, s3.colorBy, s3.colorRange, s3.ruler, s3.colormap, s3.inside], [null, 'fixed', null, null, 'coolwarm', 'below']);
    for (const p of [page, page2, page3]) {
      // waitSettled saw the latest request's own still, so the server took it; and no refusal is on show.
      assert.match(await p.locator('#status').innerText(), /Connected/);
      assert.deepEqual(p.consoleErrors, []);
    }
  });
});
