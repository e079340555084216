#!/usr/bin/python3
"""How long a DICOM series takes to load, against the same samples as a raw file.

Writes a CT series (512×512×SLICES int16, HU with slope and intercept; python3-pydicom) into a temp folder, the
same values as float32 raw, a .zip of the series (deflated) and JPEG-lossless and RLE copies (GDCM's gdcmconv),
then runs `isowave info SOURCE --json --levels 0 --degree 1` RUNS times each, interleaved, and reports the median
(min..max) of the load time `info` measures (reading, decoding, rescaling; the tree build is not counted).
Usage: bench/dicom_load.py [--slices 200] [--runs 5] [--out bench/results/dicom_load.json]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import zipfile

import numpy as np
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("ISOWAVE_BIN", os.path.join(ROOT, "build", "isowave"))


def write_series(folder, n, slices):
    os.makedirs(folder)
    series = generate_uid()
    rng = np.random.default_rng(7)
    j, i = np.mgrid[0:n, 0:n]
    volume = np.empty((slices, n, n), np.float32)
    for k in range(slices):
        d = np.sqrt((i * 0.7 - 180) ** 2 + (j * 0.7 - 180) ** 2 + (k - slices / 2) ** 2)
        hu = np.clip(1000 * (80 - d) / 3, -1000, 1000) + rng.normal(0, 20, (n, n))
        stored = np.round(hu + 1024).astype(np.int16)
        volume[k] = stored.astype(np.float32) - 1024
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
        ds.is_little_endian, ds.is_implicit_VR = True, False
        ds.Modality, ds.SeriesInstanceUID, ds.SeriesNumber = "CT", series, 1
        ds.SOPClassUID, ds.SOPInstanceUID = meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID
        ds.ImagePositionPatient, ds.ImageOrientationPatient = [0, 0, k], [1, 0, 0, 0, 1, 0]
        ds.PixelSpacing, ds.Rows, ds.Columns = [0.7, 0.7], n, n
        ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
        ds.RescaleSlope, ds.RescaleIntercept = 1, -1024
        ds.PixelData = stored.tobytes()
        ds.save_as(os.path.join(folder, f"IM{k:04d}.dcm"))
    return volume


def load_ms(source):
    r = subprocess.run([BIN, "info", source, "--json", "--levels", "0", "--degree", "1"], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"isowave info {source} failed: {r.stderr.strip()}")
    return json.loads(r.stdout)["load_ms"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slices", type=int, default=200)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "results", "dicom_load.json"))
    a = ap.parse_args()
    n = 512
    with tempfile.TemporaryDirectory() as tmp:
        series = os.path.join(tmp, "series")
        volume = write_series(series, n, a.slices)
        raw = os.path.join(tmp, f"ct_{n}x{n}x{a.slices}_float32.raw")
        volume.tofile(raw)
        with zipfile.ZipFile(os.path.join(tmp, "series.zip"), "w", zipfile.ZIP_DEFLATED) as z:
            for name in sorted(os.listdir(series)):
                z.write(os.path.join(series, name), name)
        for kind, flag in (("jpeg_lossless", "--jpeg"), ("rle", "--rle")):
            os.makedirs(os.path.join(tmp, kind))
            for name in sorted(os.listdir(series)):
                subprocess.run(["gdcmconv", flag, os.path.join(series, name), os.path.join(tmp, kind, name)], check=True)
        sources = {"raw float32": raw, "DICOM folder": series, "DICOM .zip": os.path.join(tmp, "series.zip"),
                   "DICOM JPEG lossless": os.path.join(tmp, "jpeg_lossless"), "DICOM RLE": os.path.join(tmp, "rle")}
        times = {k: [] for k in sources}
        for k in sources:  # warm-up: the page cache holds every file
            load_ms(sources[k])
        for _ in range(a.runs):
            for k, path in sources.items():
                times[k].append(load_ms(path))
    voxels = n * n * a.slices
    rows = []
    for k, t in times.items():
        med = statistics.median(t)
        rows.append({"source": k, "median_ms": round(med, 1), "min_ms": round(min(t), 1), "max_ms": round(max(t), 1),
                     "mvoxels_per_s": round(voxels / med / 1e3, 1), "runs": len(t)})
        print(f"{k:22s} {med:8.1f} ms  ({min(t):.1f}..{max(t):.1f})  {voxels / med / 1e3:6.1f} Mvoxel/s")
    raw_median = rows[0]["median_ms"]
    for r in rows:
        r["ratio_to_raw"] = round(r["median_ms"] / raw_median, 2)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump({"dims": [n, n, a.slices], "machine": os.uname().nodename, "cpus": os.cpu_count(), "rows": rows},
                  f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
