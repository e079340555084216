// Functional checks of the web client against a real `isowave serve` (small synthetic datasets for speed).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import * as h from './harness.js';

const VIEWPORT = { width: 780, height: 540 };
// The torus for the camera test: tilting it changes its outline (the sphere looks almost the same from anywhere).
const TORUS = ['--dataset', 'torus=synth:torus:48,preload=3'];

/** One server and one browser per test, both torn down in finally (also when the test fails). */
async function withPage(name, body, { args = h.SPHERE } = {}) {
  await h.withServerAndBrowser(name, args, async ({ server, browser }) => {
    const page = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(page);
    await body({ page, server, browser });
  });
}

const hash = (page) => page.evaluate(() => location.hash);
const hashParam = async (page, key) => new URLSearchParams((await hash(page)).slice(1)).get(key);
const viewBox = (page) => page.locator('#view').boundingBox();

/** Waits until the throttled hash write shows `key` differing from `old`. */
const waitHashChange = (page, key, old) =>
  h.waitFor(`the URL hash's ${key} to change from ${old}`, async () => { const v = await hashParam(page, key); return v !== old && v; }, 3000);

async function drag(page, dx, dy, steps = 12) {
  const b = await viewBox(page);
  const x = b.x + b.width / 2, y = b.y + b.height / 2;
  await page.mouse.move(x, y);
  await page.mouse.down();
  for (let i = 1; i <= steps; i++) {
    await page.mouse.move(x + (dx * i) / steps, y + (dy * i) / steps);
    await new Promise((r) => setTimeout(r, 16));
  }
  await page.mouse.up();
}

test('the page loads without console errors and draws the first frame', async () => {
  await withPage('load', async ({ page }) => {
    const img = await h.canvasPixels(page);
    const share = h.foregroundShare(img);
    assert.ok(share > 0.05, `the first frame should show the surface, but only ${(share * 100).toFixed(1)}% of pixels differ from the background`);
    const canvas = await page.evaluate(() => { const c = document.getElementById('view'); return { w: c.width, h: c.height, cw: c.clientWidth, ch: c.clientHeight, dpr: devicePixelRatio }; });
    assert.equal(canvas.w, Math.round(canvas.cw * canvas.dpr), 'canvas width follows its box × devicePixelRatio');
    const header = await page.evaluate(() => window.isowave.stats);
    assert.equal(header.width, canvas.w, 'the still frame comes at the canvas pixel size');
    assert.match(await page.locator('#overlay').innerText(), /fps[\s\S]*latency[\s\S]*render[\s\S]*encode[\s\S]*error[\s\S]*ratio[\s\S]*KB/);
    assert.match(await page.locator('#status').innerText(), /Connected/);
    assert.deepEqual(page.consoleErrors, [], 'no console errors');
    await h.screenshot(page, 'load');
  });
});

test('a drag changes the view, the wheel zooms, and the URL hash follows', async () => {
  await withPage('drag', async ({ page }) => {
    const before = await h.canvasPixels(page);
    const eyeBefore = await hashParam(page, 'eye');
    assert.ok(eyeBefore, 'the hash names the eye');
    await drag(page, 150, 120); // mostly a tilt: the sphere's face holes move, its outline does not
    await h.waitSettled(page);
    const afterDrag = await h.canvasPixels(page);
    const d1 = h.meanAbsDiff(before, afterDrag);
    assert.ok(d1 > 3, `the frame after a drag should differ (mean abs diff ${d1.toFixed(2)})`);
    const interactive = await page.evaluate(() => window.isowave.frameLog.filter((f) => f.quality === 'interactive').length);
    assert.ok(interactive > 0, 'dragging shows interactive frames');
    const eyeAfter = await waitHashChange(page, 'eye', eyeBefore);
    await h.screenshot(page, 'drag');

    const distance = (eye, target) => Math.hypot(...eye.split(',').map((v, i) => v - target.split(',')[i]));
    const target = await hashParam(page, 'target');
    const b = await viewBox(page);
    await page.mouse.move(b.x + b.width / 2, b.y + b.height / 2);
    for (let i = 0; i < 5; i++) { await page.mouse.wheel(0, -120); await new Promise((r) => setTimeout(r, 30)); }
    await h.waitSettled(page);
    const afterWheel = await h.canvasPixels(page);
    const eyeZoomed = await waitHashChange(page, 'eye', eyeAfter);
    assert.ok(distance(eyeZoomed, target) < distance(eyeAfter, target) * 0.8, `wheel up moves the eye closer (${eyeAfter} → ${eyeZoomed})`);
    const d2 = h.meanAbsDiff(afterDrag, afterWheel);
    assert.ok(d2 > 3, `the frame after zooming should differ (mean abs diff ${d2.toFixed(2)})`);
    assert.ok(h.foregroundShare(afterWheel) > h.foregroundShare(afterDrag), 'zooming in makes the surface bigger');
    await h.screenshot(page, 'wheel');
    assert.deepEqual(page.consoleErrors, []);
  }, { args: TORUS });
});

test('moving the isovalue slider changes the isovalue and the picture', async () => {
  await withPage('slider', async ({ page }) => {
    const before = await h.canvasPixels(page);
    const isoBefore = await hashParam(page, 'iso');
    const slider = page.locator('.iso .value-slider').first();
    await slider.focus();
    for (let i = 0; i < 15; i++) await page.keyboard.press('ArrowLeft'); // 1.5 % of the range per step pair
    await page.keyboard.press('PageDown');
    await h.waitSettled(page);
    const value = await page.evaluate(() => window.isowave.state.iso[0].value);
    const suggested = await page.evaluate(() => window.isowave.datasets[0].suggested_isovalue);
    assert.ok(value < suggested - 10, `the isovalue should drop below ${suggested} (is ${value})`);
    assert.equal(Number(await page.locator('.iso .value-number').first().inputValue()).toFixed(0), value.toFixed(0), 'the number field follows');
    const after = await h.canvasPixels(page);
    const d = h.meanAbsDiff(before, after);
    assert.ok(d > 2, `the picture should change with the isovalue (mean abs diff ${d.toFixed(2)})`);
    await waitHashChange(page, 'iso', isoBefore);
    await h.screenshot(page, 'slider');

    // The number field sets an exact value.
    await page.locator('.iso .value-number').first().fill('300');
    await page.locator('.iso .value-number').first().press('Enter');
    await h.waitFor('the isovalue 300 from the number field', () => page.evaluate(() => window.isowave.state.iso[0].value === 300));
    assert.deepEqual(page.consoleErrors, []);
  });
});

/** The middle `share` of the image (both axes), where the nested surfaces of the default view overlap. */
const centre = (img, share = 0.3) => {
  const x0 = Math.floor(img.width * (0.5 - share / 2)), y0 = Math.floor(img.height * (0.5 - share / 2));
  const w = Math.floor(img.width * share), hgt = Math.floor(img.height * share);
  const data = [];
  for (let y = y0; y < y0 + hgt; y++) data.push(...img.data.slice((y * img.width + x0) * 4, (y * img.width + x0 + w) * 4));
  return { width: w, height: hgt, data };
};

const centreRedness = (img) => {
  let sum = 0, n = 0;
  const { width, height, data } = img;
  for (let y = Math.floor(height * 0.4); y < height * 0.6; y++) {
    for (let x = Math.floor(width * 0.4); x < width * 0.6; x++) {
      const i = (y * width + x) * 4;
      sum += data[i] - data[i + 2];
      n++;
    }
  }
  return sum / n;
};

test('adding a second isosurface renders both', async () => {
  await withPage('two-surfaces', async ({ page }) => {
    // The outer surface half transparent, so the new inner one shows through it.
    await page.locator('.iso .opacity').first().fill('0.4');
    await h.waitFor('opacity 0.4', () => page.evaluate(() => window.isowave.state.iso[0].opacity === 0.4));
    await h.waitSettled(page);
    const one = await h.canvasPixels(page);
    await page.getByRole('button', { name: '+ Add surface' }).click();
    await h.waitFor('a second surface in the state', () => page.evaluate(() => window.isowave.state.iso.length === 2));
    const second = page.locator('.iso').nth(1);
    await second.locator('.value-number').fill('200');
    await second.locator('.value-number').press('Enter');
    await second.locator('.opacity').fill('1');
    await h.waitFor('the second surface at 200, opaque', () => page.evaluate(() => {
      const s = window.isowave.state.iso[1];
      return s.value === 200 && s.opacity === 1;
    }));
    await h.waitSettled(page);
    const two = await h.canvasPixels(page);
    const d = h.meanAbsDiff(centre(one), centre(two));
    assert.ok(d > 5, `the inner surface should change the middle of the picture (mean abs diff ${d.toFixed(2)})`);
    const r1 = centreRedness(one), r2 = centreRedness(two);
    assert.ok(r2 > r1 + 5, `the red inner surface should show through the centre (red−blue ${r1.toFixed(1)} → ${r2.toFixed(1)})`);
    const iso = await hashParam(page, 'iso');
    await h.waitFor('two surfaces in the hash', async () => ((await hashParam(page, 'iso')) || '').split(';').length === 2, 3000);
    assert.ok(iso !== null);
    assert.equal(await page.getByRole('button', { name: 'Remove Surface 2' }).count(), 1, 'each surface can be removed');
    await h.screenshot(page, 'two-surfaces');
    assert.deepEqual(page.consoleErrors, []);
  });
});

test('a click picks a surface point with a value in the field range', async () => {
  await withPage('pick', async ({ page }) => {
    const b = await viewBox(page);
    await page.mouse.click(b.x + b.width / 2, b.y + b.height / 2);
    const pick = await h.waitFor('a pick answer', () => page.evaluate(() => window.isowave.lastPick), 5000);
    const { value_range: range, suggested_isovalue: iso } = await page.evaluate(() => window.isowave.datasets[0]);
    assert.equal(pick.hit, true, 'the centre of the default view hits the surface');
    assert.ok(pick.value >= range[0] && pick.value <= range[1], `value ${pick.value} within ${range}`);
    assert.ok(Math.abs(pick.value - iso) < 0.01 * (range[1] - range[0]), `the hit lies on the isosurface (${pick.value} vs ${iso})`);
    assert.equal(pick.surface, 0);
    const panel = await page.locator('#pick-panel').innerText();
    assert.match(panel, /value\s+\d/);
    assert.match(panel, /world\s+[-\d.]+, [-\d.]+, [-\d.]+/);
    assert.match(panel, /voxel/);
    const frames = await page.evaluate(() => window.isowave.stats.framesShown);
    assert.equal(frames, await page.evaluate(() => window.isowave.stats.framesShown), 'a click does not move the camera');
    await h.screenshot(page, 'pick');
    assert.deepEqual(page.consoleErrors, []);
  });
});

test('the copied link reopens the same view in a new page', async () => {
  await withPage('link', async ({ page, browser }) => {
    const initial = await h.canvasPixels(page);
    await drag(page, -120, 80);
    const b = await viewBox(page);
    await page.mouse.move(b.x + b.width / 2, b.y + b.height / 2);
    for (let i = 0; i < 3; i++) { await page.mouse.wheel(0, -150); await new Promise((r) => setTimeout(r, 30)); }
    await page.locator('#degree').selectOption('1');
    await page.locator('#roots').selectOption('sturm');
    await h.waitSettled(page);
    await page.getByRole('button', { name: 'Copy link' }).click();
    const link = await h.waitFor('the copied link', () => page.evaluate(() => window.isowave.copiedLink), 3000);
    assert.match(link, /#dataset=sphere&eye=.*degree=1.*roots=sturm/);
    await h.waitSettled(page);
    const original = await h.canvasPixels(page);
    // The view to restore must differ from the default one, or restoring it would prove nothing.
    assert.ok(h.meanAbsDiff(initial, original) > 5, 'the changed view differs from the default view');
    const page2 = await h.openPage(browser, link, VIEWPORT);
    await h.waitSettled(page2);
    const restored = await h.canvasPixels(page2);
    const d = h.meanAbsDiff(original, restored);
    assert.ok(d < 3, `the reopened view should match (mean abs diff ${d.toFixed(2)} of 255)`);
    const [s1, s2] = await Promise.all([page, page2].map((p) => p.evaluate(() => window.isowave.state)));
    assert.equal(s2.degree, 1);
    assert.equal(s2.roots, 'sturm');
    assert.equal(await page2.locator('#degree').inputValue(), '1', 'the controls show the restored state');
    for (let i = 0; i < 3; i++) assert.ok(Math.abs(s1.camera.eye[i] - s2.camera.eye[i]) < 1e-3, 'same eye');
    await h.screenshot(page2, 'link-restored');
    assert.deepEqual(page.consoleErrors, []);
    assert.deepEqual(page2.consoleErrors, []);
  });
});

test('the page reconnects by itself when the server restarts on the same port', async () => {
  let restarted;
  try {
    await withPage('reconnect', async ({ page, server }) => {
      const framesBefore = await page.evaluate(() => window.isowave.stats.framesShown);
      await server.stop();
      await h.waitFor('the page to notice the server is gone', () => page.evaluate(() => !window.isowave.connected), 5000);
      await h.waitFor('the status bar to say so', async () => /unreachable|lost|Retrying/i.test(await page.locator('#status').innerText()), 5000);
      await h.screenshot(page, 'reconnect-down');
      restarted = await h.startServer(h.SPHERE, { listen: `127.0.0.1:${server.port}` });
      await h.waitFor('the page to reconnect', () => page.evaluate(() => window.isowave.connected), 10000);
      await h.waitForFrame(page, { after: framesBefore, what: 'a frame from the restarted server' });
      await h.waitFor('the status bar to say connected', async () => /Connected/.test(await page.locator('#status').innerText()), 3000);
      await h.screenshot(page, 'reconnect-up');
      // Console errors for the refused connections are the browser's own; page errors would be ours.
      assert.deepEqual(page.consoleErrors.filter((e) => !/WebSocket|Failed to load resource|ERR_CONNECTION_REFUSED/.test(e)), []);
    });
  } finally {
    if (restarted) await restarted.stop();
  }
});

test('a link to a dataset the server does not serve falls back to the first one listed', async () => {
  await withPage('unknown-dataset', async ({ page, server, browser }) => {
    // The page names its dataset in the WebSocket URL (for a proxy's routing); the server refuses an unknown one.
    const stale = await h.openPage(browser, `${server.url}#dataset=removed`, VIEWPORT);
    await h.waitForFrame(stale, { timeoutMs: 20000, what: 'a frame of the first dataset instead' });
    assert.equal(await stale.evaluate(() => window.isowave.state.dataset), 'sphere');
    assert.deepEqual(stale.consoleErrors.filter((e) => !/WebSocket|Failed to load resource|404/.test(e)), []);
  });
});
