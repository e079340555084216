// The page behind a proxy (deploy/cluster-local.sh: HAProxy over TLS in front of three servers): it draws its first
// frame, the instance serving it is killed (SIGKILL), and the page shows a frame from another instance without a
// reload. Run by ctest as deploy.page_failover (label deploy).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdtemp, readFile, rm } from 'node:fs/promises';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import path from 'node:path';
import * as h from './harness.js';

const freePort = () => new Promise((resolve, reject) => {
  const s = createServer();
  s.once('error', reject);
  s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => resolve(port)); });
});

async function startFleet() {
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-fleet-web-'));
  const port = await freePort();
  const child = spawn(path.join(h.repoRoot, 'deploy/cluster-local.sh'), ['--port', String(port), '--dir', dir, '--',
    ...h.SPHERE, '--web-root', h.webRoot, '--threads', '1'], { cwd: h.repoRoot, detached: true, stdio: ['ignore', 'pipe', 'pipe'],
    env: { ...process.env, ISOWAVE_BIN: h.isowaveBin } });
  let log = '';
  child.stdout.on('data', (d) => { log += d; });
  child.stderr.on('data', (d) => { log += d; });
  const stop = async () => {
    try { process.kill(-child.pid, 'SIGTERM'); } catch { /* already gone */ }
    await h.waitFor('cluster-local.sh to stop', () => child.exitCode !== null || child.signalCode !== null, 20000).catch(() => {});
    await rm(dir, { recursive: true, force: true });
  };
  let info;
  try {
    info = await h.waitFor('deploy/cluster-local.sh to be ready', async () => {
      if (child.exitCode !== null) throw new Error(`cluster-local.sh exited ${child.exitCode}:\n${log}`);
      try { return JSON.parse(await readFile(path.join(dir, 'cluster.json'), 'utf8')); } catch { return null; }
    }, 120000, 100);
  } catch (err) {
    await stop();  // whatever it started goes with it
    throw err;
  }
  return { info, get log() { return log; }, stop };
}

test('through HAProxy the page survives the loss of its server without a reload', async () => {
  const fleet = await startFleet();
  let browser;
  try {
    browser = await h.launchBrowser({ ignoreHTTPSErrors: true });
    const page = await h.openPage(browser, `${fleet.info.url}#dataset=sphere`);
    await h.waitForFrame(page, { timeoutMs: 60000, what: 'the first frame through the proxy' });
    const first = await page.evaluate(() => window.isowave.instance);
    assert.ok(first, 'the page does not know its instance');
    await page.evaluate(() => { window.notReloaded = true; });
    const framesBefore = await page.evaluate(() => window.isowave.stats.framesShown);
    const victim = fleet.info.instances.find((i) => i.name === first);
    process.kill(victim.pid, 'SIGKILL');
    const t0 = Date.now();
    await h.waitFor('the page to reconnect to another instance', () => page.evaluate((gone) =>
      window.isowave.connected && window.isowave.instance && window.isowave.instance !== gone, first), 10000);
    await h.waitForFrame(page, { after: framesBefore, what: 'a frame from a surviving instance' });
    const tookMs = Date.now() - t0;
    assert.equal(await page.evaluate(() => window.notReloaded), true, 'the page was reloaded');
    const second = await page.evaluate(() => window.isowave.instance);
    assert.notEqual(second, first);
    await h.screenshot(page, 'fleet-after-failover');
    console.log(JSON.stringify({ test: 'deploy_page_failover', from: first, to: second, frame_again_ms: tookMs }));
    assert.deepEqual(page.consoleErrors.filter((e) => !/WebSocket|Failed to load resource|ERR_CONNECTION/.test(e)), []);
  } catch (err) {
    console.error(fleet.log);
    throw err;
  } finally {
    if (browser) await browser.close();
    await fleet.stop();
  }
});
