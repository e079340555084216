#!/usr/bin/env python3
"""Compact trees (issue 22 §2): resident memory, accuracy and frame time of 32-, 16- and 8-bit coefficients.

Per scene: `isowave info --coef-bits B --json` (resident bytes against the float32 volume, level 0's error at
the samples), then rounds of `isowave render --repeat R` per width, interleaved so that every width sees the same
machine, and each width's float frame's depth against the reference: the float32 tree rendered in double
(holes, false hits, median / p99 / max depth difference in voxels of the finest spacing).

    /usr/bin/python3 bench/compact_trees.py build/isowave [--rounds 3] [--repeat 5] [--out bench/results/compact_trees.json]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
SCENES = [
    {"name": "foot_256_d3", "volume": [str(SHARED / "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz")],
     "view": ["--eye", "127.5,-725.6,127.5", "--target", "127.5,127.5,127.5", "--fovy", "30", "--iso", "40"],
     "spacing": 1.0},
    {"name": "headsq_d3", "volume": [str(SHARED / "data/lossless/vtk_headsq_quarter_64x64x93_int16le.raw.gz"),
                                     "--spacing", "3.2,3.2,1.5"],
     "view": ["--up", "0,0,-1", "--iso", "1150"], "spacing": 1.5},
]
BITS = [32, 16, 8]


def run(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--out", default=str(ROOT / "bench/results/compact_trees.json"))
    a = ap.parse_args()
    report = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "size": a.size, "scenes": []}
    with tempfile.TemporaryDirectory() as tmp:
        for sc in SCENES:
            base = [a.binary, "render", *sc["volume"], "--degree", "3", "--size", a.size, *sc["view"]]
            ref_path = os.path.join(tmp, "ref.npy")
            run(base + ["--precision", "double", "--out", os.path.join(tmp, "ref.png"), "--depth", ref_path])
            ref = np.load(ref_path)
            rows = {}
            for bits in BITS:
                info = json.loads(run([a.binary, "info", *sc["volume"], "--degree", "3", "--coef-bits", str(bits),
                                       "--json"]).stdout)
                rows[bits] = {"resident_bytes": info["resident_bytes"], "resident_ratio": info["resident_ratio"],
                              "level0_error_at_samples": info["error"], "frame_ms": []}
            for _ in range(a.rounds):
                for bits in BITS:
                    depth = os.path.join(tmp, f"d{bits}.npy")
                    stats = os.path.join(tmp, f"s{bits}.json")
                    run(base + ["--coef-bits", str(bits), "--repeat", str(a.repeat), "--out",
                                os.path.join(tmp, f"f{bits}.png"), "--depth", depth, "--stats", stats])
                    rows[bits]["frame_ms"].append(json.load(open(stats))["frame_ms"]["median"])
                    d = np.load(depth)
                    both = np.isfinite(d) & np.isfinite(ref)
                    diff = np.abs(d[both] - ref[both]) / sc["spacing"]
                    rows[bits]["depth_vs_double_float32_tree"] = {
                        "holes": int((np.isfinite(ref) & ~np.isfinite(d)).sum()),
                        "false_hits": int((~np.isfinite(ref) & np.isfinite(d)).sum()),
                        "median_voxels": float(np.median(diff)), "p99_voxels": float(np.percentile(diff, 99)),
                        "max_voxels": float(diff.max()), "compared": int(both.sum())}
            for bits in BITS:
                r = rows[bits]
                r["frame_ms_median"] = statistics.median(r["frame_ms"])
                r["time_ratio_vs_32_per_round"] = [t / t32 for t, t32 in zip(r["frame_ms"], rows[32]["frame_ms"])]
                r["time_ratio_vs_32_median"] = statistics.median(r["time_ratio_vs_32_per_round"])
            report["scenes"].append({"scene": sc["name"], "bits": rows})
            print(json.dumps({sc["name"]: rows}, indent=1), file=sys.stderr)
    Path(a.out).write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
