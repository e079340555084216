// The detail control as an error budget (issue 22): "exact" (level 0), "≤ 0.5 px", "≤ 2 px" (the auto level
// within that many pixels of level 0) and "fastest" (auto, no bound), what each sends, the error the overlay
// shows from the frame header's lod, and the link that keeps it. Against a real `isowave serve` (the sphere).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import * as h from './harness.js';
import { describeLod } from '../../web/js/overlay.js';

const VIEWPORT = { width: 780, height: 540 };
const sent = (page) => page.evaluate(() => window.isowave.pacer.lastSent.body);
const lod = (page) => page.evaluate(() => window.isowave.stats.lod);
const errorLine = async (page) => (await page.locator('#overlay').innerText()).split('\n').find((l) => l.startsWith('error')) || '';
const hashDetail = (page) => page.evaluate(() => new URLSearchParams(location.hash.slice(1)).get('detail'));

test('describeLod words a header lod', () => {
  assert.equal(describeLod({ bounded: true, max_px: 0.3721, p99_px: 0.25, levels: [10, 5, 1] }), '≤ 0.37 px (p99 0.25) · levels 0–2');
  assert.equal(describeLod({ bounded: true, max_px: 0, p99_px: 0, levels: [42, 0, 0] }), 'exact · levels 0');
  assert.equal(describeLod({ bounded: false, max_px: null, p99_px: null, levels: [0, 7, 3] }), 'unbounded · levels 1–2');
  assert.equal(describeLod({ bounded: true, max_px: 0, p99_px: 0, levels: [0, 0] }), 'exact', 'no hit: no levels');
  assert.equal(describeLod(undefined), '–', 'a server without lod');
});

test('the detail control: four budgets, their requests, the error shown, the link', { timeout: 120000 }, async () => {
  await h.withServerAndBrowser('detail', h.SPHERE, async ({ server, browser }) => {
    const page = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(page);
    assert.deepEqual(await page.locator('#detail option').allTextContents(), ['exact (level 0)', '≤ 0.5 px', '≤ 2 px', 'fastest (unbounded)']);

    // The default: auto within half a pixel, and the frame says it kept to it.
    assert.equal(await page.locator('#detail').inputValue(), '0.5');
    let body = await sent(page);
    assert.equal(body.level, 'auto');
    assert.equal(body.lod_pixels, 0.5);
    let l = await lod(page);
    assert.equal(l.bounded, true);
    assert.ok(l.max_px <= 0.5, `max ${l.max_px} px within the 0.5 px budget`);
    assert.match(await errorLine(page), /^error +(≤ [\d.]+ px \(p99 [\d.]+\)|exact) · levels \d/);

    const choose = async (value) => {
      await page.locator('#detail').selectOption(value);
      await h.waitFor(`a request with detail ${value}`, async () => (await hashDetail(page)) === value, 3000);
      await h.waitSettled(page);
      return sent(page);
    };

    body = await choose('exact');
    assert.equal(body.level, 0);
    assert.equal('lod_pixels' in body, false, 'level 0 needs no budget');
    l = await lod(page);
    assert.deepEqual([l.bounded, l.max_px, l.p99_px], [true, 0, 0]);
    assert.match(await errorLine(page), /^error +exact · levels 0$/);

    body = await choose('2');
    assert.deepEqual([body.level, body.lod_pixels], ['auto', 2]);
    l = await lod(page);
    assert.ok(l.bounded && l.max_px <= 2, JSON.stringify(l));
    assert.match(await errorLine(page), /^error +(≤ [\d.]+ px \(p99 [\d.]+\)|exact) · levels \d/);

    body = await choose('fastest');
    assert.deepEqual([body.level, body.lod_pixels], ['auto', 'fastest']);
    l = await lod(page);
    assert.deepEqual([l.bounded, l.max_px], [false, null]);
    assert.match(await errorLine(page), /^error +unbounded · levels \d/);

    // The link keeps it; a link from before the budget with level=0 opens exact, any other level the default.
    const again = await h.openPage(browser, `${server.url}#${(await page.evaluate(() => location.hash)).slice(1)}`, VIEWPORT);
    await h.waitSettled(again);
    assert.equal(await again.locator('#detail').inputValue(), 'fastest');
    assert.equal((await sent(again)).lod_pixels, 'fastest');
    for (const [old, want] of [['level=0', 'exact'], ['level=2', '0.5'], ['detail=3', '0.5']]) {
      const p = await h.openPage(browser, `${server.url}#dataset=sphere&${old}`, VIEWPORT);
      await h.waitSettled(p);
      assert.equal(await p.locator('#detail').inputValue(), want, old);
      await h.waitFor(`${old}: the hash rewritten with detail=${want}`, async () => (await hashDetail(p)) === want, 3000);
      await p.close();
    }
    assert.deepEqual([...page.consoleErrors, ...again.consoleErrors], [], 'no console errors');
    await h.screenshot(page, 'detail');
  });
});
