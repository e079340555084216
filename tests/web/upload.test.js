// Uploads from the page against a real `isowave serve --allow-upload`: a file dropped on the view, a DICOM
// folder zipped in the page, the token asked once per tab, the refusals shown; and the page's zip writer read
// back by Python's zipfile.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { execFile } from 'node:child_process';
import { promisify } from 'node:util';
import { mkdtemp, mkdir, rm, writeFile, readdir } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import * as h from './harness.js';
import { ballsField, nrrdBytes, writeCtSeries } from './volumes.js';

const VIEWPORT = { width: 780, height: 540 };
const TOKEN = 'upload-secret-7f3a';
const MAX_BYTES = 2 * 1024 * 1024;

/** Drops files on the view as a user's drag would end: dragenter, dragover, drop with a DataTransfer. */
async function dropFiles(page, files) {
  await page.evaluate((files) => {
    const dt = new DataTransfer();
    for (const f of files) {
      const bytes = Uint8Array.from(atob(f.base64), (c) => c.charCodeAt(0));
      dt.items.add(new File([bytes], f.name));
    }
    const target = document.getElementById('view');
    for (const type of ['dragenter', 'dragover', 'drop']) {
      target.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
    }
  }, files.map((f) => ({ name: f.name, base64: Buffer.from(f.bytes).toString('base64') })));
}

/** Records what the upload panel shows (progress values while visible, errors) from now on. */
const watchUploadPanel = (page) => page.evaluate(() => {
  const log = (window.uploadLog = { progress: [], errors: [] });
  const progress = document.getElementById('upload-progress');
  const bar = progress.querySelector('progress');
  new MutationObserver(() => { if (!progress.hidden) log.progress.push(bar.value); }).observe(progress, { attributes: true, subtree: true, childList: true, characterData: true });
  const box = document.getElementById('upload-error');
  new MutationObserver(() => { if (!box.hidden && box.textContent) log.errors.push(box.textContent); }).observe(box, { attributes: true, childList: true, characterData: true, subtree: true });
});

const uploadError = (page, what, re) => h.waitFor(what, async () => {
  const box = page.locator('#upload-error');
  if (!(await box.isVisible())) return null;
  const text = await box.innerText();
  return re.test(text) ? text : null;
}, 15000);

const opened = (page, name) => h.waitFor(`the uploaded dataset ${name} to be shown`, () => page.evaluate((name) => {
  const w = window.isowave;
  const sent = w.pacer.lastSent;
  return w.state && w.state.dataset === name && sent && sent.body.dataset === name && w.frameView.shown && w.frameView.shown.id === sent.id && !w.uploading;
}, name), 30000);

test('a dropped file and a chosen DICOM folder are uploaded with the upload token, opened, and refusals are shown', async () => {
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-upload-'));
  const dataDir = path.join(dir, 'data');
  const tokenFile = path.join(dir, 'upload-token');
  await writeFile(tokenFile, `${TOKEN}\n`, { mode: 0o600 });
  await mkdir(dataDir);
  const series = path.join(dir, 'series');
  await writeCtSeries(series);
  const dims = [24, 24, 24];
  const nrrd = nrrdBytes(dims, ballsField(dims, [{ centre: [11.5, 11.5, 11.5], radius: 8 }]));
  // The upload settings as --config keys (the config-file form of the serve flags).
  const config = path.join(dir, 'config.json');
  await writeFile(config, JSON.stringify({ allow_upload: true, upload_token_file: tokenFile, max_upload_bytes: MAX_BYTES }));
  const server = await h.startServer(['--config', config, '--data-dir', dataDir, ...h.SPHERE]);
  let browser;
  try {
    browser = await h.launchBrowser();
    const page = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(page);
    const posts = [];
    page.on('request', (r) => { if (r.method() === 'POST' && new URL(r.url()).pathname === '/api/datasets') posts.push({ url: r.url(), headers: r.headers() }); });
    assert.equal(await page.locator('#upload').isVisible(), true, 'the upload panel is offered');
    assert.match(await page.locator('#upload').innerText(), /at most 2\.0 MB/);
    await watchUploadPanel(page);

    // 1. A NRRD dropped on the view: the token is asked for, the file sent, the dataset opened.
    await dropFiles(page, [{ name: 'ball.nrrd', bytes: nrrd }]);
    await page.locator('#upload-token-dialog').waitFor({ state: 'visible' });
    await page.locator('#upload-token').fill(TOKEN);
    await page.locator('#upload-token-dialog').getByRole('button', { name: 'Upload' }).click();
    await opened(page, 'ball');
    await h.waitSettled(page);
    assert.ok(h.foregroundShare(await h.canvasPixels(page)) > 0.05, 'the uploaded ball is drawn');
    assert.equal(posts.length, 1);
    assert.equal(posts[0].headers.authorization, `Bearer ${TOKEN}`, 'the token goes as a bearer header');
    assert.equal(new URL(posts[0].url).search, '?name=ball', 'and never in the URL');
    assert.ok(!(await page.evaluate(() => location.href)).includes(TOKEN), 'nor in the page URL');
    assert.equal(await page.evaluate(() => sessionStorage.getItem('isowave.uploadToken')), TOKEN, 'kept for this tab');
    const progress = await page.evaluate(() => window.uploadLog.progress);
    assert.ok(progress.length > 0 && progress[progress.length - 1] === 1, `the progress bar was shown and reached the end (${progress})`);
    assert.equal(await page.locator('#upload-progress').isHidden(), true, 'and is gone afterwards');
    assert.ok((await readdir(dataDir)).includes('ball.nrrd'), 'the server stored it');
    assert.match(await page.locator('#dataset').innerText(), /ball/);

    // 2. A folder of DICOM files: zipped in the page, no second token question, opened as a CT.
    await page.locator('#upload-folder').setInputFiles(series);
    await opened(page, 'series');
    assert.equal(await page.locator('#upload-token-dialog').isVisible(), false, 'the token is asked once per tab');
    assert.equal(posts[1].headers['content-type'], 'application/zip');
    const info = await page.evaluate(() => window.isowave.datasets.find((d) => d.name === 'series'));
    assert.equal(info.modality, 'CT');
    assert.equal(await page.getByRole('group', { name: 'CT presets' }).isVisible(), true, 'a CT upload gets the presets');
    await h.screenshot(page, 'upload-series');

    // 3. The same name again: 409, said clearly; then under the name typed in the Name field.
    await dropFiles(page, [{ name: 'ball.nrrd', bytes: nrrd }]);
    await uploadError(page, 'the conflict', /\(409\).*exists already.*another name/);
    await page.locator('#upload-name').fill('ball-2');
    await dropFiles(page, [{ name: 'ball.nrrd', bytes: nrrd }]);
    await opened(page, 'ball-2');
    assert.equal(await page.locator('#upload-error').isHidden(), true, 'a good upload clears the last error');
    assert.equal(await page.locator('#upload-name').inputValue(), '', 'and the name it used');

    // 4. Over the server's limit: refused in the page, nothing sent.
    const before = posts.length;
    await dropFiles(page, [{ name: 'big.nii', bytes: new Uint8Array(MAX_BYTES + 1024 * 1024) }]);
    await uploadError(page, 'the size refusal', /big\.nii is 3\.0 MB; this server takes uploads of at most 2\.0 MB\. Nothing was sent/);
    assert.equal(posts.length, before, 'an oversized file is not sent');

    // 5. Not a volume: the server's 400 with its message.
    await dropFiles(page, [{ name: 'notes.nii', bytes: Buffer.from('these are not voxels\n'.repeat(100)) }]);
    await uploadError(page, 'the bad upload', /\(400\).*bad_request.*not a volume/);
    assert.equal(await page.evaluate(() => window.isowave.state.dataset), 'ball-2', 'a refused upload leaves the view alone');
    assert.match(await page.locator('#status').innerText(), /Upload.*bad_request/);

    // 6. Another tab asks again; a wrong token is refused (401) and forgotten.
    const tab = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(tab);
    await dropFiles(tab, [{ name: 'other.nrrd', bytes: nrrd }]);
    await tab.locator('#upload-token-dialog').waitFor({ state: 'visible' });
    await tab.locator('#upload-token').fill('not-the-token');
    await tab.locator('#upload-token').press('Enter');
    await uploadError(tab, 'the token refusal', /\(401\).*unauthorized.*asked for it again/);
    assert.equal(await tab.evaluate(() => sessionStorage.getItem('isowave.uploadToken')), null, 'a refused token is not kept');
    assert.ok(!(await readdir(dataDir)).some((f) => f.startsWith('other')), 'nothing stored for the refused upload');
    await h.screenshot(tab, 'upload-refused');
    assert.deepEqual(page.consoleErrors.filter((e) => !/Failed to load resource/.test(e)), []);
  } catch (err) {
    if (server.log) err.message += `\n--- server log ---\n${server.log.slice(-2000)}`;
    throw err;
  } finally {
    if (browser) {
      for (const p of browser.context.pages()) await h.screenshot(p, 'upload-final').catch(() => {});
      await browser.close();
    }
    await server.stop();
    await rm(dir, { recursive: true, force: true });
  }
});

test("the page's zip writer makes archives that Python's zipfile reads back, and a server without uploads offers none", async () => {
  const dir = await mkdtemp(path.join(tmpdir(), 'isowave-zip-'));
  const server = await h.startServer(h.SPHERE);
  let browser;
  try {
    browser = await h.launchBrowser();
    const page = await h.openPage(browser, server.url, VIEWPORT);
    await h.waitSettled(page);
    assert.equal(await page.locator('#upload').isHidden(), true, 'no upload panel without --allow-upload');
    const posts = [];
    page.on('request', (r) => { if (r.method() === 'POST') posts.push(r.url()); });
    await dropFiles(page, [{ name: 'ball.nrrd', bytes: Buffer.from('NRRD0004\n') }]);
    assert.equal(await page.locator('#upload-token-dialog').isVisible(), false);
    assert.deepEqual(posts, [], 'a drop sends nothing');

    const made = await page.evaluate(async () => {
      const zip = await import('/js/zip.js');
      let seed = 12345;
      const random = (n) => Uint8Array.from({ length: n }, () => { seed = (seed * 1103515245 + 12345) >>> 0; return seed >>> 24; });
      const entries = [
        { path: 'series/IM0001.dcm', blob: new Blob([random(70001)]), lastModified: Date.UTC(2024, 4, 17, 10, 30, 44) },
        { path: 'series/sub/größe ünïcode.txt', blob: new Blob(['héllo wörld\n']) },
        { path: 'series/empty', blob: new Blob([]) },
        { path: 'series/IM0002.dcm', blob: new Blob([random(3)]) },
      ];
      const b64 = async (blob) => { const a = new Uint8Array(await blob.arrayBuffer()); let s = ''; for (const x of a) s += String.fromCharCode(x); return btoa(s); };
      const blob = await zip.zipStore(entries);
      return {
        zip: await b64(blob),
        size: blob.size,
        predicted: zip.zipSize(entries.map((e) => ({ path: e.path, size: e.blob.size }))),
        crcCheck: zip.crc32(new TextEncoder().encode('123456789')),
        entries: await Promise.all(entries.map(async (e) => ({ path: e.path, data: await b64(e.blob) }))),
      };
    });
    assert.equal(made.crcCheck, 0xcbf43926, 'CRC-32 of "123456789" is the standard check value');
    assert.equal(made.size, made.predicted, 'zipSize predicts the archive size (used for the size check before sending)');
    const zipFile = path.join(dir, 'made.zip');
    await writeFile(zipFile, Buffer.from(made.zip, 'base64'));
    const script = `
import base64, json, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
bad = z.testzip()
out = {"bad": bad, "files": [], "methods": [], "times": []}
for i in z.infolist():
    out["files"].append({"path": i.filename, "data": base64.b64encode(z.read(i)).decode()})
    out["methods"].append(i.compress_type)
    out["times"].append(list(i.date_time))
print(json.dumps(out))`;
    const { stdout } = await promisify(execFile)('/usr/bin/python3', ['-c', script, zipFile]);
    const read = JSON.parse(stdout);
    assert.equal(read.bad, null, 'every CRC-32 checks out (zipfile.testzip)');
    assert.deepEqual(read.files, made.entries, 'the same names (UTF-8) and bytes come back');
    assert.deepEqual(read.methods, [0, 0, 0, 0], 'stored, not compressed');
    const local = new Date(Date.UTC(2024, 4, 17, 10, 30, 44));
    assert.deepEqual(read.times[0], [local.getFullYear(), local.getMonth() + 1, local.getDate(), local.getHours(), local.getMinutes(), 44], 'the modification time, to 2 s');
    // unzip(1) too, when installed: a second reader.
    try {
      const { stdout: list } = await promisify(execFile)('unzip', ['-t', zipFile]);
      assert.match(list, /No errors detected/);
    } catch (err) {
      if (err.code !== 'ENOENT') throw err;
    }
  } finally {
    if (browser) await browser.close();
    await server.stop();
    await rm(dir, { recursive: true, force: true });
  }
});
