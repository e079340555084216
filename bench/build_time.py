#!/usr/bin/python3
"""Median render-tree build time and memory over repeated `isowave info --json` runs.

Usage: bench/build_time.py [VOLUME] [RUNS] [extra isowave info flags...]
The build is prefilter + wavelet levels + bounds; each run is a fresh process (its first-touch memory costs
included, as a user of the CLI would see them).
"""
import json
import statistics
import subprocess
import sys
from pathlib import Path

root = Path(__file__).resolve().parent.parent
volume = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/lossless/vtk_embryo_256x256x256_uint8.raw.gz"
runs = int(sys.argv[2]) if len(sys.argv) > 2 else 7
extra = sys.argv[3:]
results = []
for _ in range(runs):
    out = subprocess.run([str(root / "build" / "isowave"), "info", volume, "--json", *extra],
                         check=True, capture_output=True, text=True, cwd=root).stdout
    results.append(json.loads(out))
total = [r["build_ms"]["total"] for r in results]
parts = {k: statistics.median(r["build_ms"][k] for r in results) for k in ("prefilter", "wavelet", "compress", "bounds")}
first = results[0]
print(f"{first['source']}: dims {first['dims']}, degree {first['degree']}, {len(first['levels'])} levels")
print(f"build ms: median {statistics.median(total):.1f} (min {min(total):.1f}, max {max(total):.1f}) over {runs} runs; "
      + ", ".join(f"{k} {v:.1f}" for k, v in parts.items()))
print(f"resident: {first['resident_bytes'] / 2**20:.2f} MiB = {first['resident_ratio']:.3f} x the float32 volume")
