#!/usr/bin/python3
"""Looking inside (issue 21): what clip planes, caps and colouring cost, and that frames without them are unchanged.

Usage: bench/look_inside.py NEW_ISOWAVE [--old OLD_ISOWAVE] [--rounds N] [--out bench/results]

1. With --old: every golden case of ../shared/golden/cases.json rendered by OLD and NEW (the default float
   packets path, and one ray at a time in double), PNG, depth and normals compared byte for byte (cmp).
2. The 256³ foot (degree 3, iso 40, 800×600, the front view of the issue): the frame with nothing clipped, the
   near half clipped away (caps on and off), the right half clipped away, a crop box of half the volume, and
   colour by value, mean and Gaussian curvature; with --old, OLD's frame too. Each round runs every
   configuration in turn (`render --repeat 9`: median of 9 frames after a warm-up); a figure is the median over
   rounds of those medians, with the rounds' min..max, and each ratio is the median of the per-round ratios.
"""
import argparse
import filecmp
import json
import os
import statistics
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("ISO_SHARED_DIR", ROOT.parent / "shared"))
FOOT = str(SHARED / "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz")
VIEW = ["--degree", "3", "--iso", "40", "--size", "800x600", "--eye", "127.5,-725.6,127.5",
        "--target", "127.5,127.5,127.5", "--up", "0,0,1", "--fovy", "30"]
CONFIGS = [
    ("nothing clipped", []),
    ("near half clipped away, caps", ["--clip", "0,-1,0,-127.5"]),
    ("near half clipped away, no caps", ["--clip", "0,-1,0,-127.5:nocap"]),
    ("right half clipped away (x > 127.5)", ["--clip", "x=127.5"]),
    ("crop box x,z in [64, 192]", ["--crop", "64,0,64,192,255,192"]),
    ("colour by value", ["--color-by", "value"]),
    ("colour by mean curvature", ["--color-by", "mean_curvature"]),
    ("colour by Gaussian curvature", ["--color-by", "gaussian_curvature"]),
]


def render(binary, volume, args, tmp, tag, repeat=9):
    out = Path(tmp)
    cmd = [binary, "render", volume, *args, "--out", str(out / f"{tag}.png"), "--depth", str(out / f"{tag}.npy"),
           "--normals", str(out / f"{tag}.normals.npy"), "--stats", str(out / f"{tag}.json"), "--repeat", str(repeat)]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return json.loads((out / f"{tag}.json").read_text())["frame_ms"]["median"]


def golden_identity(old, new, tmp):
    cases = json.loads((SHARED / "golden/cases.json").read_text())
    rows, same = [], 0
    for case in cases:
        cam = case["camera"]
        args = ["--degree", str(case["degree"]), "--mode", case["mode"], "--iso", str(case["iso"]),
                "--spacing", ",".join(str(s) for s in case["spacing"]), "--size", f"{case['width']}x{case['height']}",
                "--eye", ",".join(map(str, cam["eye"])), "--target", ",".join(map(str, cam["target"])),
                "--up", ",".join(map(str, cam["up"])), "--fovy", str(cam["fovy"])]
        for path in (["--precision", "float"], ["--precision", "double", "--packets", "off"]):
            tag = case["case"] + "_" + path[1]
            volume = str(SHARED / case["volume"])
            render(old, volume, args + path, tmp, "old_" + tag, repeat=0)
            render(new, volume, args + path, tmp, "new_" + tag, repeat=0)
            ok = all(filecmp.cmp(Path(tmp) / f"old_{tag}{ext}", Path(tmp) / f"new_{tag}{ext}", shallow=False)
                     for ext in (".png", ".npy", ".normals.npy"))
            same += ok
            rows.append({"case": tag, "identical": ok})
    return {"cases": len(rows), "identical": same, "rows": rows}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("new")
    ap.add_argument("--old")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "bench/results"))
    ap.add_argument("--identity-only", action="store_true", help="only part 1 (needs --old); writes nothing")
    a = ap.parse_args()
    new = str(Path(a.new).resolve())
    old = str(Path(a.old).resolve()) if a.old else None
    result = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "rounds": a.rounds, "view": VIEW}
    with tempfile.TemporaryDirectory() as tmp:
        if old:
            result["golden_identity"] = golden_identity(old, new, tmp)
            g = result["golden_identity"]
            print(f"golden cases, old vs new: {g['identical']}/{g['cases']} byte-identical (png, depth, normals)")
            for row in g["rows"]:
                if not row["identical"]:
                    print("  differs:", row["case"])
            if a.identity_only:
                return
        configs = list(CONFIGS) + ([("old build, nothing clipped", None)] if old else [])
        times = {name: [] for name, _ in configs}
        for _ in range(a.rounds):
            for i, (name, extra) in enumerate(configs):
                binary, args = (old, []) if extra is None else (new, extra)
                times[name].append(render(binary, FOOT, VIEW + args, tmp, f"c{i}"))
    base = times["nothing clipped"]
    rows = []
    for name, _ in configs:
        t = times[name]
        ratios = [x / b for x, b in zip(t, base)]
        rows.append({"config": name, "frame_ms_median": statistics.median(t), "frame_ms_min": min(t),
                     "frame_ms_max": max(t), "ratio_to_unclipped": statistics.median(ratios),
                     "ratio_min": min(ratios), "ratio_max": max(ratios)})
        print(f"{name:40s} {statistics.median(t):8.1f} ms ({min(t):.1f}..{max(t):.1f})  "
              f"x{statistics.median(ratios):.3f} ({min(ratios):.3f}..{max(ratios):.3f})")
    result["frames"] = rows
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "look_inside.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
