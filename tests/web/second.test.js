// Colouring by a second dataset on the same grid (a dose or PET volume over a CT surface), against a real
// `isowave serve` with three synthetic volumes: `sphere` (|x − c|², 40³), `ramp` (i + j/2 + k/4, 40³: the same
// grid, 1 spacing) and `small` (a torus, 32³: another grid, which the server refuses as a second dataset). The
// sphere's surface at 200 (radius √200 ≈ 14.1 about the centre 19.5) coloured by the ramp shows the ramp's values
// through viridis over the ramp's value range [0, 68.25].
//
// Against a server without second datasets every request check passes up to the first frame, which is refused.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import * as h from './harness.js';
import { mapColor } from '../../web/js/legend.js';

const ARGS = ['--dataset', 'sphere=synth:sphere:40,preload=3', '--dataset', 'ramp=synth:ramp:40,preload=3', '--dataset', 'small=synth:torus:32'];
const VIEWPORT = { width: 780, height: 540 };
const C = [19.5, 19.5, 19.5], R = Math.sqrt(200);
const ramp = (p) => p[0] + p[1] / 2 + p[2] / 4;
const norm = (v) => { const l = Math.hypot(...v); return v.map((x) => x / l); };

const sent = (page) => page.evaluate(() => window.isowave.pacer.lastSent.body);
const open = async (browser, url) => { const p = await h.openPage(browser, url, VIEWPORT); await h.waitSettled(p, 30000); return p; };

/** Points on the sphere facing the eye: t = 0 the one nearest it, t = ±1 about 37° to its side, down and up the
 *  ramp (along its gradient less the gradient's part along the view). */
async function spherePoints(page) {
  const { eye } = await page.evaluate(() => window.isowave.state.camera);
  const e = norm(eye.map((x, k) => x - C[k])), g = [1, 0.5, 0.25], ge = g[0] * e[0] + g[1] * e[1] + g[2] * e[2];
  const u = norm(g.map((x, k) => x - ge * e[k]));
  return [-1, 0, 1].map((t) => norm(e.map((x, k) => (t ? 0.8 : 1) * x + 0.6 * t * u[k])).map((x, k) => C[k] + R * x));
}

/** Canvas pixel of world point p and the mean colour of a 7×7 patch there. */
const patchAt = (page, p) => page.evaluate(async (p) => {
  const { project } = await import('./js/camera.js');
  const c = document.getElementById('view');
  const [x, y] = project(window.isowave.state.camera, p, c.width, c.height).map(Math.round);
  const d = c.getContext('2d').getImageData(x - 3, y - 3, 7, 7).data, sum = [0, 0, 0];
  for (let i = 0; i < d.length; i += 4) for (let k = 0; k < 3; k++) sum[k] += d[i + k] / 49;
  return { x: x * c.clientWidth / c.width, y: y * c.clientHeight / c.height, rgb: sum };
}, p);

/** The t in [0, 1] whose viridis colour has the hue of rgb (the headlight scales a colour and adds white: the
 *  colour less its grey part is what is kept). */
function viridisT(rgb) {
  const chroma = (c) => { const m = (c[0] + c[1] + c[2]) / 3; return c.map((x) => x - m); };
  const u = chroma(rgb);
  let best = 0, bestCos = -2;
  for (let i = 0; i <= 200; i++) {
    const c = chroma(mapColor('viridis', i / 200));
    const cos = (c[0] * u[0] + c[1] * u[1] + c[2] * u[2]) / (Math.hypot(...c) * Math.hypot(...u) || 1);
    if (cos > bestCos) { bestCos = cos; best = i / 200; }
  }
  return best;
}

test('colouring the sphere by the ramp: only same-grid datasets offered, request, legend, picture, pick, link', { timeout: 240000 }, async () => {
  await h.withServerAndBrowser('second-dataset', ARGS, async ({ server, browser }) => {
    // Seen from above (+z): the ramp grows across the screen.
    const page = await open(browser, `${server.url}#dataset=sphere&eye=19.5,19.5,90&target=19.5,19.5,19.5&up=0,1,0&iso=200:e6cc99:1`);
    const fixed = await h.canvasPixels(page);

    // Offered: the ramp (same dims and spacing), not the torus (32³) nor the sphere itself.
    const option = page.locator('#color-by option[value=second_dataset]');
    assert.equal(await option.isDisabled(), false, 'the sphere has a dataset on its grid: the option is enabled');
    assert.equal(await page.locator('#second').isVisible(), false, 'no dataset select before colouring by one');
    await page.locator('#color-by').selectOption('second_dataset');
    assert.deepEqual(await page.locator('#second option').allTextContents(), ['ramp'], 'only the same-grid dataset is offered');
    assert.equal(await page.locator('#second').isVisible(), true);

    // The request (checked before its frame: a refused one never settles).
    const body = await h.waitFor('the request colouring by a second dataset', async () => { const b = await sent(page); return b.color_by ? b : null; }, 5000);
    assert.deepEqual([body.color_by, body.second_dataset], ['second_dataset', 'ramp']);
    await h.waitSettled(page, 30000);

    // The legend: the header's by and the ramp's value range, drawn with the ramp's name.
    const legend = await page.evaluate(() => window.isowave.legend);
    const rampRange = (await page.evaluate(() => window.isowave.datasets.find((d) => d.name === 'ramp').value_range));
    assert.equal(legend.by, 'second_dataset', JSON.stringify(legend));
    assert.deepEqual(legend.range, rampRange, `the legend's range is the ramp's (${JSON.stringify(legend)})`);
    const legendText = await page.locator('#legend').innerText();
    assert.match(legendText, /second dataset ramp/, `the legend names the second dataset:\n${legendText}`);
    assert.match(legendText, /\b0\b[\s\S]*68\.25/, `the legend's ends are the ramp's:\n${legendText}`);

    // The picture: no longer the fixed colour, and across the sphere the ramp's values through viridis (the
    // sphere's own value is the same all over its surface: by value it would be one colour).
    await h.screenshot(page, 'second-dataset-ramp');
    const diff = h.meanAbsDiff(fixed, await h.canvasPixels(page));
    assert.ok(diff > 3, `the picture changes from fixed colours (mean abs diff ${diff.toFixed(2)})`);
    const points = await spherePoints(page);
    const ts = [];
    for (const p of points) {
      const { rgb } = await patchAt(page, p);
      const want = ramp(p) / rampRange[1], got = viridisT(rgb);
      ts.push(got);
      assert.ok(Math.abs(got - want) < 0.12, `at ${p.map((x) => x.toFixed(1))} the colour ${rgb.map(Math.round)} reads as viridis(${got.toFixed(2)}), expected viridis(${want.toFixed(2)}) for the ramp's ${ramp(p).toFixed(1)}`);
    }
    assert.ok(ts[2] - ts[0] > 0.2, `the colour follows the ramp across the sphere (viridis ${ts.map((t) => t.toFixed(2))})`);

    // A pick reports the ramp's value at the hit, and the panel shows it with the ramp's name.
    const front = await patchAt(page, points[1]);
    const b = await page.locator('#view').boundingBox();
    await page.mouse.click(b.x + front.x, b.y + front.y);
    const pick = await h.waitFor('a pick answer', () => page.evaluate(() => window.isowave.lastPick), 5000);
    assert.equal(pick.hit, true);
    assert.ok(Math.abs(pick.second_value - ramp(pick.world)) < 0.05, `second_value ${pick.second_value} is the ramp at ${pick.world} (${ramp(pick.world)})`);
    const panel = await page.locator('#pick-panel').innerText();
    const m = /ramp:\s+([-\d.]+)/.exec(panel);
    assert.ok(m && Math.abs(Number(m[1]) - pick.second_value) < 0.01, `the pick panel shows the ramp's value:\n${panel}`);

    // Reopening the link colours by the ramp again.
    await h.waitFor('the second dataset in the URL', async () => /color=second_dataset&second=ramp/.test(await page.evaluate(() => location.hash)), 3000);
    const page2 = await open(browser, await page.evaluate(() => location.href));
    const body2 = await sent(page2);
    assert.deepEqual([body2.color_by, body2.second_dataset], ['second_dataset', 'ramp'], 'the reopened page sends the same colouring');
    assert.deepEqual([await page2.locator('#color-by').inputValue(), await page2.locator('#second').inputValue()], ['second_dataset', 'ramp']);
    assert.equal((await page2.evaluate(() => window.isowave.legend)).by, 'second_dataset');
    for (const p of [page, page2]) {
      assert.match(await p.locator('#status').innerText(), /Connected/);
      assert.deepEqual(p.consoleErrors, []);
    }
  });
});

test('no second dataset on another grid: the option disabled, old links fall back to fixed colours', { timeout: 240000 }, async () => {
  await h.withServerAndBrowser('second-dataset-other-grid', ARGS, async ({ server, browser }) => {
    // The torus has no dataset on its grid.
    const page = await open(browser, `${server.url}#dataset=small`);
    const option = page.locator('#color-by option[value=second_dataset]');
    assert.equal(await option.isDisabled(), true, 'nothing shares the torus grid: the option is disabled');
    assert.match(await option.getAttribute('title'), /grid/, 'its tooltip says why');

    // Links naming a second dataset on another grid, or one no longer served: fixed colours, nothing refused.
    const pages = [page];
    for (const hash of ['dataset=sphere&color=second_dataset&second=small', 'dataset=sphere&color=second_dataset&second=gone', 'dataset=small&color=second_dataset&second=ramp']) {
      const p = await open(browser, `${server.url}#${hash}`);
      const body = await sent(p);
      assert.deepEqual([body.color_by, body.second_dataset, await p.locator('#color-by').inputValue()], [undefined, undefined, 'fixed'], `${hash}: fixed colours`);
      pages.push(p);
    }
    for (const p of pages) {
      assert.match(await p.locator('#status').innerText(), /Connected/);
      assert.deepEqual(p.consoleErrors, []);
    }
  });
});
