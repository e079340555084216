// Shared test harness: a real `isowave serve` on an ephemeral port, a headless Debian Chromium through
// playwright-core, helpers to read frames off the page, bounded waits that say what they waited for.
import { spawn } from 'node:child_process';
import { mkdtemp, readFile, rm, mkdir, writeFile } from 'node:fs/promises';
import { existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
export const repoRoot = path.resolve(here, '../..');
export const isowaveBin = process.env.ISOWAVE_BIN || path.resolve(here, '../../build/isowave');
export const artifactsDir = process.env.ISOWAVE_ARTIFACTS || path.join(repoRoot, 'build/web-artifacts');
// A different web root (the page served from elsewhere, e.g. a deliberately broken copy to see a test fail).
export const webRoot = process.env.ISOWAVE_WEB_ROOT || path.join(repoRoot, 'web');
export const SPHERE = ['--dataset', 'sphere=synth:sphere:48,preload=3', '--dataset', 'torus=synth:torus:48'];

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** Polls `probe` until it returns a truthy value; throws `what` with the last value after `timeoutMs`. */
export async function waitFor(what, probe, timeoutMs = 10000, everyMs = 50) {
  const deadline = Date.now() + timeoutMs;
  let last;
  while (Date.now() < deadline) {
    last = await probe();
    if (last) return last;
    await sleep(everyMs);
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what} (last: ${JSON.stringify(last)})`);
}

/** Starts `isowave serve`; resolves once the port file is written. listen: 'host:port' (default port 0). */
export async function startServer(args = SPHERE, { listen = '127.0.0.1:0', timeoutMs = 60000 } = {}) {
  if (!existsSync(isowaveBin)) throw new Error(`isowave binary not found at ${isowaveBin} (set ISOWAVE_BIN)`);
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-web-'));
  const portFile = path.join(dir, 'port');
  const child = spawn(isowaveBin, ['serve', '--listen', listen, '--port-file', portFile, '--log-level', 'warn', '--web-root', webRoot, ...args], {
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let log = '';
  child.stdout.on('data', (d) => { log += d; });
  child.stderr.on('data', (d) => { log += d; });
  let exited = null;
  child.on('exit', (code, signal) => { exited = { code, signal }; });
  const server = { child, dir, get log() { return log; }, port: 0, url: '', stop: () => stopServer(server) };
  try {
    await waitFor('the server to write its port file', async () => {
      if (exited) throw new Error(`isowave serve exited early (${JSON.stringify(exited)}):\n${log}`);
      try {
        const text = (await readFile(portFile, 'utf8')).trim();
        return /^\d+$/.test(text) ? text : null;
      } catch {
        return null;
      }
    }, timeoutMs);
  } catch (err) {
    await stopServer(server);
    throw err;
  }
  server.port = Number((await readFile(portFile, 'utf8')).trim());
  server.url = `http://127.0.0.1:${server.port}/`;
  return server;
}

/** SIGTERM, then SIGKILL if it has not exited within 3 s; removes its temp folder. */
export async function stopServer(server) {
  const { child } = server;
  if (child.exitCode === null && child.signalCode === null) {
    const gone = new Promise((r) => child.once('exit', r));
    child.kill('SIGTERM');
    const timer = setTimeout(() => child.kill('SIGKILL'), 3000);
    await gone;
    clearTimeout(timer);
  }
  await rm(server.dir, { recursive: true, force: true });
}

/** Waits until the server's dataset tree for `degree` is built (so timings measure rendering, not building). */
export async function waitForTree(server, dataset, degree = 3, timeoutMs = 120000) {
  await waitFor(`${dataset} degree ${degree} to be built`, async () => {
    const r = await fetch(`${server.url}api/datasets`);
    const body = await r.json();
    const d = body.datasets.find((x) => x.name === dataset);
    return d && d.degrees_built.includes(degree) && d.levels > 0;
  }, timeoutMs, 250);
}

/** ignoreHTTPSErrors: for a proxy with its own self-signed certificate (tests/web/fleet.test.js). */
export async function launchBrowser({ ignoreHTTPSErrors = false } = {}) {
  if (!existsSync('/usr/bin/chromium')) throw new Error('/usr/bin/chromium is missing: apt-get install -y chromium chromium-driver');
  const userDataDir = await mkdtemp(path.join(tmpdir(), 'isowave-chromium-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: '/usr/bin/chromium',
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync'],
    viewport: { width: 1280, height: 800 },
    ignoreHTTPSErrors,
  });
  return {
    context,
    async close() {
      await context.close().catch(() => {});
      await rm(userDataDir, { recursive: true, force: true });
    },
  };
}

/** A new page that records console errors and page errors (the "no console errors" check). */
/**
 * Starts a server with `args` and a browser, runs body({ server, browser }), and tears both down in finally (also
 * when the test fails: the server's log is added to the error, every page is screenshotted as NAME-final).
 */
export async function withServerAndBrowser(name, args, body) {
  const server = await startServer(args);
  let browser;
  try {
    browser = await launchBrowser();
    await body({ server, browser });
  } catch (err) {
    if (server.log) err.message += `\n--- server log ---\n${server.log.slice(-2000)}`;
    throw err;
  } finally {
    if (browser) {
      for (const p of browser.context.pages()) await screenshot(p, `${name}-final`).catch(() => {});
      await browser.close();
    }
    await server.stop();
  }
}

export async function openPage(browser, url, { width = 1280, height = 800 } = {}) {
  const page = await browser.context.newPage();
  await page.setViewportSize({ width, height });
  page.consoleErrors = [];
  page.on('console', (m) => { if (m.type() === 'error') page.consoleErrors.push(m.text()); });
  page.on('pageerror', (e) => page.consoleErrors.push(String(e)));
  await page.goto(url);
  return page;
}

/** The number of frames shown so far; waits for one more than `after` (a still unless `anyQuality`). */
export async function waitForFrame(page, { after = 0, still = true, timeoutMs = 15000, what = 'a new frame' } = {}) {
  return waitFor(what, () => page.evaluate(({ after, still }) => {
    const s = window.isowave && window.isowave.stats;
    const p = window.isowave && window.isowave.pacer;
    if (!s || s.framesShown <= after) return null;
    if (still && (s.quality !== 'still' || p.inFlight || p.queued)) return null;
    return s.framesShown;
  }, { after, still }), timeoutMs);
}

/** Waits until the newest request has its still frame on screen (nothing in flight or queued). */
export async function waitSettled(page, timeoutMs = 15000) {
  return waitFor('the view to settle on a still frame of the latest request', () => page.evaluate(() => {
    const w = window.isowave;
    if (!w || !w.pacer.lastSent || w.pacer.inFlight || w.pacer.queued) return null;
    const shown = w.frameView.shown;
    return shown && shown.id === w.pacer.lastSent.id && shown.quality === 'still' ? shown.id : null;
  }), timeoutMs);
}

/** The canvas's pixels as {width, height, data: number[]} (RGBA), read in the page. */
export async function canvasPixels(page) {
  return page.evaluate(() => {
    const c = document.getElementById('view');
    const g = c.getContext('2d');
    const d = g.getImageData(0, 0, c.width, c.height);
    return { width: c.width, height: c.height, data: Array.from(d.data) };
  });
}

/** Mean absolute difference of RGB over the two images, in 0..255. */
export function meanAbsDiff(a, b) {
  if (a.width !== b.width || a.height !== b.height) return Infinity;
  let sum = 0, n = 0;
  for (let i = 0; i < a.data.length; i += 4) {
    sum += Math.abs(a.data[i] - b.data[i]) + Math.abs(a.data[i + 1] - b.data[i + 1]) + Math.abs(a.data[i + 2] - b.data[i + 2]);
    n += 3;
  }
  return sum / n;
}

/** Share of pixels that are not (near) the black background. */
export function foregroundShare(img) {
  let n = 0;
  for (let i = 0; i < img.data.length; i += 4) if (img.data[i] + img.data[i + 1] + img.data[i + 2] > 24) n++;
  return n / (img.data.length / 4);
}

export async function screenshot(page, name) {
  await mkdir(artifactsDir, { recursive: true });
  const file = path.join(artifactsDir, `${name}.png`);
  await page.screenshot({ path: file });
  return file;
}

export async function writeArtifact(name, text) {
  await mkdir(artifactsDir, { recursive: true });
  await writeFile(path.join(artifactsDir, name), text);
}

export function median(values) {
  const s = [...values].sort((a, b) => a - b);
  const m = s.length >> 1;
  return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
}
