// A small store-only ZIP writer (PKWARE APPNOTE 6.3: local headers, central directory, end record; no
// compression, no ZIP64), so a dropped folder — a DICOM series — can be sent as one .zip. DICOM pixel data is
// mostly incompressible or already compressed, and storing keeps the page's work to one CRC-32 pass.

const MAX_ZIP_BYTES = 0xffffffff; // no ZIP64: every size and offset fits 32 bits
const MAX_ENTRIES = 0xffff;

let crcTable = null;

/** CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320) of bytes, continuing from `crc` (0 to start). */
export function crc32(bytes, crc = 0) {
  if (!crcTable) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let c = ~crc >>> 0;
  for (let i = 0; i < bytes.length; i++) c = crcTable[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return ~c >>> 0;
}

/** MS-DOS time and date fields of a JavaScript time (local time, 2 s resolution, 1980..2107). */
function dosDateTime(ms) {
  const d = new Date(Number.isFinite(ms) ? ms : Date.now());
  const year = Math.min(2107, Math.max(1980, d.getFullYear()));
  const time = (d.getHours() << 11) | (d.getMinutes() << 5) | (d.getSeconds() >> 1);
  const date = ((year - 1980) << 9) | ((d.getMonth() + 1) << 5) | d.getDate();
  return { time, date };
}

/** A header: a signature, then little-endian fields [[bytes, value], ...]. */
function record(signature, fields) {
  const view = new DataView(new ArrayBuffer(4 + fields.reduce((n, [b]) => n + b, 0)));
  view.setUint32(0, signature, true);
  let at = 4;
  for (const [b, v] of fields) {
    if (b === 2) view.setUint16(at, v, true);
    else view.setUint32(at, v, true);
    at += b;
  }
  return view.buffer;
}

/** An entry's name as stored: UTF-8, '/' between folders, no leading '/'. */
const entryName = (path) => new TextEncoder().encode(path.replace(/\\/g, '/').replace(/^\/+/, ''));

/** The size of the store-only zip of these entries ({path, size}), before reading any of them. */
export function zipSize(entries) {
  return entries.reduce((n, e) => n + 30 + 46 + 2 * entryName(e.path).length + e.size, 22);
}

/**
 * Zips entries [{path, blob, lastModified?}] (a File is a Blob) into one Blob, stored uncompressed.
 * `onProgress(bytesRead, totalBytes)` follows the CRC pass. Paths use '/' and name files (folders are implied).
 * Throws for more than 65535 entries or 4 GiB (ZIP64 is not written).
 */
export async function zipStore(entries, { onProgress } = {}) {
  if (entries.length > MAX_ENTRIES) throw new Error(`too many files for a zip (${entries.length}; at most ${MAX_ENTRIES})`);
  const sizeOfAll = zipSize(entries.map((e) => ({ path: e.path, size: e.blob.size })));
  if (sizeOfAll > MAX_ZIP_BYTES) throw new Error('the folder is over 4 GiB, too big for a zip without ZIP64');
  const dataBytes = entries.reduce((n, e) => n + e.blob.size, 0);
  const parts = [];
  const central = [];
  let offset = 0;
  let read = 0;
  for (const e of entries) {
    const name = entryName(e.path);
    const bytes = new Uint8Array(await e.blob.arrayBuffer());
    const crc = crc32(bytes);
    read += bytes.length;
    if (onProgress) onProgress(read, dataBytes);
    const { time, date } = dosDateTime(e.lastModified ?? e.blob.lastModified);
    // Version 1.0 (stored), flags bit 11 (UTF-8 name), method 0, time, date, CRC, sizes, name length, no extra.
    const common = [[2, 10], [2, 0x0800], [2, 0], [2, time], [2, date], [4, crc], [4, bytes.length], [4, bytes.length], [2, name.length], [2, 0]];
    parts.push(record(0x04034b50, common), name, e.blob);
    // Central directory: made by Unix / 2.0, no comment, disk 0, a regular rw-r--r-- file, its local header's offset.
    central.push(record(0x02014b50, [[2, (3 << 8) | 20], ...common, [2, 0], [2, 0], [2, 0], [4, (0o100644 << 16) >>> 0], [4, offset]]), name);
    offset += 30 + name.length + bytes.length;
  }
  const cdSize = central.reduce((n, p) => n + p.byteLength, 0);
  const end = record(0x06054b50, [[2, 0], [2, 0], [2, entries.length], [2, entries.length], [4, cdSize], [4, offset], [2, 0]]);
  return new Blob([...parts, ...central, end], { type: 'application/zip' });
}
