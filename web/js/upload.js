// Uploads (when hello says uploads.enabled): a file or folder (zipped by zip.js) dropped on the view or chosen,
// POSTed to /api/datasets?name=NAME with the upload token (asked once per tab, kept in sessionStorage, only ever
// sent as a bearer header), with a progress bar; the new dataset is then opened.
import { zipStore, zipSize } from './zip.js';

const TOKEN_KEY = 'isowave.uploadToken';
/** Sent as they are; anything else (a folder, several files, a .dcm file) is zipped. */
const AS_IS = /\.(nrrd|nii|nii\.gz|zip)$/i;
const NAME_MAX = 64;

const $ = (id) => document.getElementById(id);

export function formatBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KB`;
  if (n < 1024 ** 3) return `${(n / 1024 ** 2).toFixed(1)} MB`;
  return `${(n / 1024 ** 3).toFixed(2)} GB`;
}

/** A dataset name (1..64 of A-Z a-z 0-9 _ . -, no leading '.', no '..') from a file name. */
export function datasetNameFrom(fileName) {
  const base = (String(fileName).split(/[\\/]/).filter(Boolean).pop() || '').replace(/\.(nii\.gz|nii|nrrd|nhdr|zip|gz|dcm)$/i, '');
  const name = base.replace(/[^A-Za-z0-9_.-]+/g, '_').replace(/\.{2,}/g, '.').replace(/^[._]+/, '').slice(0, NAME_MAX).replace(/[._]+$/, '');
  return name || 'upload';
}

export const validDatasetName = (name) => /^[A-Za-z0-9_.-]{1,64}$/.test(name) && !name.startsWith('.') && !name.includes('..');

/** Every file under a dropped directory entry, with its path ("series/IM001"). */
async function walkEntry(entry, out) {
  if (entry.isFile) {
    const file = await new Promise((resolve, reject) => entry.file(resolve, reject));
    out.push({ path: entry.fullPath.replace(/^\/+/, ''), blob: file });
    return;
  }
  const reader = entry.createReader();
  // readEntries answers in batches (100 in Chromium) until an empty one.
  for (;;) {
    const batch = await new Promise((resolve, reject) => reader.readEntries(resolve, reject));
    if (!batch.length) break;
    for (const child of batch) await walkEntry(child, out);
  }
}

/** The upload panel, the drop zone, the token dialog and the request. host: {baseUrl, status: StatusBar,
 *  opened(info): called with the 201 answer's DatasetInfo}. */
export class Uploader {
  constructor(host) {
    Object.assign(this, { host, enabled: false, maxBytes: 0, xhr: null, busy: false });
    this.progress = $('upload-progress');
    this.bar = this.progress.querySelector('progress');
    this.errorBox = $('upload-error');
    for (const kind of ['file', 'folder']) {
      $(`upload-${kind}-button`).addEventListener('click', () => $(`upload-${kind}`).click());
      $(`upload-${kind}`).addEventListener('change', (e) => this.fromInput(e.target));
    }
    $('upload-cancel').addEventListener('click', () => this.xhr && this.xhr.abort());
    const zone = $('drop-zone');
    let depth = 0; // dragenter/dragleave pairs of the children
    const files = (e) => this.enabled && e.dataTransfer && [...e.dataTransfer.types].includes('Files');
    const on = (type, handler) => zone.parentElement.addEventListener(type, (e) => {
      // Without uploads the browser handles drops as before.
      if (!files(e)) return;
      e.preventDefault();
      handler(e);
    });
    on('dragenter', () => { depth++; zone.hidden = false; });
    on('dragover', (e) => { e.dataTransfer.dropEffect = 'copy'; });
    on('dragleave', () => { if (depth > 0 && --depth === 0) zone.hidden = true; });
    on('drop', (e) => { depth = 0; zone.hidden = true; this.fromDrop(e.dataTransfer); });
  }

  /** hello.uploads: {enabled, max_bytes}; absent means no uploads. */
  configure(uploads) {
    this.enabled = !!(uploads && uploads.enabled);
    this.maxBytes = Number(uploads?.max_bytes) > 0 ? Number(uploads.max_bytes) : Infinity;
    $('upload').hidden = !this.enabled;
    $('upload-limit').textContent = Number.isFinite(this.maxBytes) ? ` (at most ${formatBytes(this.maxBytes)})` : '';
  }

  async fromInput(input) {
    const files = [...input.files];
    input.value = ''; // so that the same file again fires change
    if (!files.length) return;
    // webkitdirectory: the paths start with the folder's name.
    const folder = files[0].webkitRelativePath ? files[0].webkitRelativePath.split('/')[0] : '';
    await this.start(files.map((f) => ({ path: f.webkitRelativePath || f.name, blob: f })), folder);
  }

  async fromDrop(dataTransfer) {
    try {
      const items = [...(dataTransfer.items || [])].filter((i) => i.kind === 'file');
      const entries = items.map((i) => (i.webkitGetAsEntry ? i.webkitGetAsEntry() : null));
      if (entries.length && entries.every(Boolean) && entries.some((e) => e.isDirectory)) {
        const files = [];
        for (const entry of entries) await walkEntry(entry, files);
        const folder = entries.length === 1 ? entries[0].name : '';
        return await this.start(files, folder);
      }
      const files = [...dataTransfer.files].map((f) => ({ path: f.name, blob: f }));
      if (files.length) await this.start(files, '');
    } catch (err) {
      this.fail(`Could not read what was dropped: ${err.message}`);
    }
  }

  /** files: [{path, blob}]; folder: the dropped folder's name, or ''. */
  async start(files, folder) {
    if (!this.enabled) return;
    if (this.busy) return this.fail('An upload is running; wait for it or cancel it first.');
    this.busy = true;
    this.errorBox.hidden = true;
    try {
      await this.run(files, folder);
    } catch (err) {
      this.fail(`Could not zip the files: ${err.message}`);
    } finally {
      this.busy = false;
      this.xhr = null;
      this.progress.hidden = true;
    }
  }

  async run(files, folder) {
    if (!files.length) return this.fail(`The folder ${folder} holds no files.`);
    const single = !folder && files.length === 1 && AS_IS.test(files[0].path);
    const name = $('upload-name').value.trim() || datasetNameFrom(folder || files[0].path);
    if (!validDatasetName(name)) return this.fail(`"${name}" cannot name a dataset: use 1 to 64 letters, digits, _ . or - (no leading dot).`);
    const size = single ? files[0].blob.size : zipSize(files.map((f) => ({ path: f.path, size: f.blob.size })));
    const what = single ? files[0].path : `${folder ? `the folder ${folder}` : 'the files'} (${files.length}, zipped)`;
    if (size > this.maxBytes) return this.fail(`${what} is ${formatBytes(size)}; this server takes uploads of at most ${formatBytes(this.maxBytes)}. Nothing was sent.`);
    const token = await this.uploadToken();
    if (!token) return this.fail("Upload cancelled: it needs the server's upload token.");
    const zipping = `Zipping ${what}…`;
    const body = single ? files[0].blob : await zipStore(files, { onProgress: (done, total) => this.show(total ? done / total : 1, zipping) });
    await this.send(body, name, token, what, single ? 'application/octet-stream' : 'application/zip');
  }

  /** The tab's upload token: asked for once, kept in sessionStorage; '' when cancelled. */
  async uploadToken() {
    const kept = sessionStorage.getItem(TOKEN_KEY);
    if (kept) return kept;
    const dialog = $('upload-token-dialog'), input = $('upload-token');
    dialog.returnValue = '';
    dialog.showModal();
    await new Promise((resolve) => dialog.addEventListener('close', resolve, { once: true }));
    const token = dialog.returnValue === 'ok' ? input.value.trim() : '';
    input.value = '';
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    return token;
  }

  send(body, name, token, what, contentType) {
    return new Promise((resolve) => {
      const url = new URL(`api/datasets?name=${encodeURIComponent(name)}`, this.host.baseUrl); // no hash: a relative URL's query drops it
      const xhr = (this.xhr = new XMLHttpRequest());
      xhr.open('POST', url);
      xhr.setRequestHeader('Authorization', `Bearer ${token}`);
      xhr.setRequestHeader('Content-Type', contentType);
      this.show(0, `Uploading ${what} as ${name}…`, true);
      xhr.upload.addEventListener('progress', (e) => {
        const total = e.lengthComputable ? e.total : body.size;
        this.show(total ? e.loaded / total : 0, `Uploading ${name}: ${formatBytes(e.loaded)} of ${formatBytes(total)}`, true);
      });
      xhr.upload.addEventListener('load', () => this.show(1, `Uploaded ${name}; the server is reading it…`, true));
      const end = (fn) => () => { resolve(); fn(); };
      xhr.addEventListener('load', end(() => {
        let answer = null;
        try { answer = JSON.parse(xhr.responseText); } catch { /* reported with the status */ }
        if (xhr.status === 201 && answer && answer.name) {
          this.host.status.message('ok', `Uploaded ${what}: opened as dataset ${answer.name}.`, 6000);
          $('upload-name').value = ''; // a typed name served once
          this.host.opened(answer);
        } else {
          this.refused(xhr.status, answer && answer.error, name);
        }
      }));
      xhr.addEventListener('error', end(() => this.fail(`The upload of ${name} failed: the connection broke (is the server up?).`)));
      xhr.addEventListener('abort', end(() => this.fail(`The upload of ${name} was cancelled.`)));
      xhr.send(body);
    });
  }

  /** A refusal, with what the user can do. */
  refused(status, error, name) {
    const said = error ? `${error.code}: ${error.message || ''}`.trim().replace(/\.$/, '') : `HTTP ${status}`;
    const advice = {
      401: ' The upload token was refused; you will be asked for it again.',
      403: ' This server takes no uploads now.',
      503: ' The server is busy with other uploads; try again in a moment.',
      409: ' Type another name in the Name field and try again.',
      413: ' The file is over the server\'s upload limit.',
    }[status] ?? '';
    if (status === 401) sessionStorage.removeItem(TOKEN_KEY);
    this.fail(`The upload of ${name} was refused (${status}) — ${said}.${advice}`, error);
  }

  show(fraction, text, cancellable = false) {
    this.progress.hidden = false;
    this.bar.value = Math.max(0, Math.min(1, fraction));
    this.progress.querySelector('.upload-text').textContent = text;
    $('upload-cancel').hidden = !cancellable;
  }

  fail(text, serverError = null) {
    this.errorBox.hidden = false;
    this.errorBox.textContent = text;
    if (serverError) this.host.status.serverError(serverError, 'Upload');
    else this.host.status.message('error', text, 8000);
  }
}
