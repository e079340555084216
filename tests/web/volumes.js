// Test volumes written by the browser tests: small analytic fields as NIfTI-1 (with a qform and sform, so the
// server reports a patient orientation) and NRRD, and a CT DICOM series through make_ct_series.py (pydicom).
import { execFile } from 'node:child_process';
import { promisify } from 'node:util';
import { writeFile } from 'node:fs/promises';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));

/**
 * float32 samples v[i + nx*(j + ny*k)] of a union of balls in index space: 100 inside, 0 outside, a smooth
 * 2-voxel ramp between (so any isovalue in (0, 100) shows the same shape). balls: [{centre: [i,j,k], radius}].
 */
export function ballsField(dims, balls) {
  const [nx, ny, nz] = dims;
  const out = new Float32Array(nx * ny * nz);
  for (let k = 0; k < nz; k++) {
    for (let j = 0; j < ny; j++) {
      for (let i = 0; i < nx; i++) {
        let sdf = Infinity;
        for (const b of balls) sdf = Math.min(sdf, Math.hypot(i - b.centre[0], j - b.centre[1], k - b.centre[2]) - b.radius);
        out[i + nx * (j + ny * k)] = 100 * Math.max(0, Math.min(1, 0.5 - sdf / 2));
      }
    }
  }
  return out;
}

/**
 * A single-file NIfTI-1 (.nii), little-endian float32, with qform_code = sform_code = 1 (scanner) describing
 * `ras` (the 3×3 rotation whose column n is the RAS direction of index n; det +1) and spacing.
 */
export function niftiBytes(dims, spacing, samples, ras) {
  const header = Buffer.alloc(352);
  header.writeInt32LE(348, 0);
  header.write('r', 38);
  [3, ...dims, 1, 1, 1, 1].forEach((d, n) => header.writeInt16LE(d, 40 + 2 * n));
  header.writeInt16LE(16, 70); // datatype: float32
  header.writeInt16LE(32, 72); // bitpix
  [1, ...spacing, 0, 0, 0, 0].forEach((p, n) => header.writeFloatLE(p, 76 + 4 * n)); // pixdim[0] = qfac = 1
  header.writeFloatLE(352, 108); // vox_offset
  header.writeFloatLE(1, 112); // scl_slope
  header.writeFloatLE(0, 116);
  header.writeUInt8(2, 123); // xyzt_units: mm
  header.writeInt16LE(1, 252); // qform_code
  header.writeInt16LE(1, 254); // sform_code
  // The quaternion of `ras` (trace > −1 for the rotations used here): a = √(1 + trace) / 2.
  const a = Math.sqrt(1 + ras[0][0] + ras[1][1] + ras[2][2]) / 2;
  const b = (ras[2][1] - ras[1][2]) / (4 * a), c = (ras[0][2] - ras[2][0]) / (4 * a), d = (ras[1][0] - ras[0][1]) / (4 * a);
  [b, c, d, 0, 0, 0].forEach((q, n) => header.writeFloatLE(q, 256 + 4 * n));
  for (let r = 0; r < 3; r++) {
    for (let col = 0; col < 3; col++) header.writeFloatLE(ras[r][col] * spacing[col], 280 + 16 * r + 4 * col);
    header.writeFloatLE(0, 280 + 16 * r + 12);
  }
  header.write('n+1\0', 344, 'latin1');
  return Buffer.concat([header, Buffer.from(samples.buffer, samples.byteOffset, samples.byteLength)]);
}

/** An attached-data NRRD (float, raw, little-endian). */
export function nrrdBytes(dims, samples) {
  const header = `NRRD0004\ntype: float\ndimension: 3\nsizes: ${dims.join(' ')}\nspacings: 1 1 1\nendian: little\nencoding: raw\n\n`;
  return Buffer.concat([Buffer.from(header, 'latin1'), Buffer.from(samples.buffer, samples.byteOffset, samples.byteLength)]);
}

export async function writeNifti(file, dims, spacing, samples, ras) {
  await writeFile(file, niftiBytes(dims, spacing, samples, ras));
  return file;
}

/** The CT series of make_ct_series.py into `dir`; resolves to what it printed (its geometry, as JSON). */
export async function writeCtSeries(dir) {
  const { stdout } = await promisify(execFile)('/usr/bin/python3', [path.join(here, 'make_ct_series.py'), dir]);
  return JSON.parse(stdout);
}
