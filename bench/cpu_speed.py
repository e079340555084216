#!/usr/bin/python3
"""Old against new CPU build, side by side in one run: frame times, ray polynomials and depth maps (which must be
bit-identical) for the issue-11 configurations, and tree build time and peak memory on the synthetic sphere.
Frames run the new build twice, with its ray packets (the default) and with `--packets off` (one ray at a time),
and, with --prev, an intermediate build too.

Usage: bench/cpu_speed.py OLD_ISOWAVE NEW_ISOWAVE [--prev PREV_ISOWAVE] [--rounds N] [--out bench/results]
Each round runs every configuration with each binary in turn (`render --repeat 9`: median of 9 frames after a
warm-up); the figure per binary is the median over rounds of those medians, with the spread of the rounds.
Builds: `info --json` under /usr/bin/time, peak RSS of the whole process (volume included).
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("ISO_SHARED_DIR", ROOT.parent / "shared"))
FOOT = str(SHARED / "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz")
FRAMES = [
    ("foot 128³, iso 80, tri-linear", ["--downsample", "2", "--degree", "1", "--iso", "80"]),
    ("foot 128³, iso 80, tri-quadratic", ["--downsample", "2", "--degree", "2", "--iso", "80"]),
    ("foot 128³, iso 80, tri-cubic", ["--downsample", "2", "--degree", "3", "--iso", "80"]),
    ("foot 256³, iso 80, tri-cubic", ["--degree", "3", "--iso", "80"]),
    ("foot 256³, iso 40, tri-cubic", ["--degree", "3", "--iso", "40"]),
    ("foot 256³, iso 80, tri-cubic, auto level, 512×384", ["--degree", "3", "--iso", "80", "--level", "auto", "--size", "512x384"]),
]
BUILDS = [64, 128, 256, 512]


def render(binary, args, tmp, tag):
    stats, depth = Path(tmp) / f"{tag}.json", Path(tmp) / f"{tag}.npy"
    subprocess.run([*binary, "render", FOOT, *args, "--out", str(Path(tmp) / f"{tag}.png"), "--depth", str(depth),
                    "--stats", str(stats), "--repeat", "9"], check=True, capture_output=True, cwd=ROOT)
    s = json.loads(stats.read_text())
    return s["frame_ms"]["median"], s["polynomials_solved"], s["nodes_tested"], depth.read_bytes()


def build(binary, n):
    with tempfile.NamedTemporaryFile() as t:
        out = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", t.name, binary, "info", f"synth:sphere:{n}",
                              "--degree", "3", "--json"], check=True, capture_output=True, text=True, cwd=ROOT).stdout
        rss_kib = int(Path(t.name).read_text().split()[-1])
    info = json.loads(out)
    return info["build_ms"]["total"], rss_kib * 1024, info["resident_bytes"]


def spread(values):
    return f"{statistics.median(values):.1f} ({min(values):.1f}–{max(values):.1f})"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--prev", help="an intermediate build, shown between old and new")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "out/bench"))  # bench/results holds the committed figures
    a = ap.parse_args()
    rows, builds = [], []
    with tempfile.TemporaryDirectory() as tmp:
        variants = {"old": ([a.old], []), **({"prev": ([a.prev], [])} if a.prev else {}),
                    "scalar": ([a.new], ["--packets", "off"]), "new": ([a.new], [])}
        for name, args in FRAMES:
            t = {k: [] for k in variants}
            seen = {}
            for r in range(a.rounds):
                for which, (binary, extra) in variants.items():
                    ms, polys, nodes, depth = render(binary, args + extra, tmp, f"{which}{r}")
                    t[which].append(ms)
                    seen[which] = (polys, nodes, depth)
            rows.append({"config": name, "args": args, **{f"{k}_ms": v for k, v in t.items()},
                         "old_polys": seen["old"][0], "new_polys": seen["new"][0],
                         "old_nodes": seen["old"][1], "new_nodes": seen["new"][1],
                         "depth_identical": all(x[2] == seen["old"][2] for x in seen.values())})
            print(name, spread(t["old"]), "->", spread(t["scalar"]), "->", spread(t["new"]),
                  "identical" if rows[-1]["depth_identical"] else "DIFFERENT", flush=True)
        for n in BUILDS:
            b = {"old": [], "new": []}
            for r in range(a.rounds):
                for which in ("old", "new"):
                    b[which].append(build(getattr(a, which), n))
            builds.append({"n": n, **{f"{w}_{k}": [x[i] for x in b[w]] for w in ("old", "new")
                                      for i, k in enumerate(("ms", "peak_rss", "resident"))}})
            print(f"sphere {n}³", spread([x[0] for x in b["old"]]), "->", spread([x[0] for x in b["new"]]), flush=True)
    out = Path(a.out)
    (out / "cpu_speed.json").write_text(json.dumps({"frames": rows, "builds": builds}, indent=1) + "\n")
    prev_arg = f" --prev {a.prev}" if a.prev else ""
    md = ["# CPU speed: old against new, one run", "",
          f"`bench/cpu_speed.py {a.old} {a.new}{prev_arg} --rounds {a.rounds}`; 800×600 unless said, bench's default",
          "camera, bernstein, float, level 0 unless said. ms: median over rounds of each round's median of 9 frames",
          "(range of the rounds). \"one ray\": the new build with `--packets off`; \"packets\": its default. Depth",
          "maps compared byte for byte across every column.", "",
          "| configuration | old ms |" + (" prev ms |" if a.prev else "") + " one ray ms | packets ms | packets/old |"
          " packets/one ray | ray polynomials old → new | nodes old → new | depth maps |",
          "|---|--:|" + ("--:|" if a.prev else "") + "--:|--:|--:|--:|--:|--:|---|"]
    for r in rows:
        med = {k: statistics.median(r[f"{k}_ms"]) for k in variants}
        prev_cell = f" {spread(r['prev_ms'])} |" if a.prev else ""
        md.append(f"| {r['config']} | {spread(r['old_ms'])} |{prev_cell} {spread(r['scalar_ms'])} | {spread(r['new_ms'])} | "
                  f"{med['new'] / med['old']:.2f} | {med['new'] / med['scalar']:.2f} | "
                  f"{r['old_polys']:,} → {r['new_polys']:,} | {r['old_nodes']:,} → {r['new_nodes']:,} | "
                  f"{'identical' if r['depth_identical'] else 'DIFFERENT'} |")
    md += ["", "Tree build, synthetic sphere, degree 3 (`isowave info --json`; peak RSS of the process, volume included):", "",
           "| n³ | old ms | new ms | old peak RSS | new peak RSS | resident tree old → new | new peak / tree |",
           "|---|--:|--:|--:|--:|--:|--:|"]
    for b in builds:
        gib = lambda v: f"{statistics.median(v) / 2**30:.3f} GiB"
        md.append(f"| {b['n']} | {spread(b['old_ms'])} | {spread(b['new_ms'])} | {gib(b['old_peak_rss'])} | "
                  f"{gib(b['new_peak_rss'])} | {gib(b['old_resident'])} → {gib(b['new_resident'])} | "
                  f"{statistics.median(b['new_peak_rss']) / statistics.median(b['new_resident']):.2f} |")
    (out / "cpu_speed.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
