#!/usr/bin/env python3
"""Error-bounded auto level against level 0 (issue 22 §1): time and error, side by side in one run.

For each scene and orbit view, renders level 0 and `--level auto` at the budgets given (and "fastest") with
`isowave render --repeat R`, and compares each auto frame's depth map with level 0's: holes (level 0 hits the
auto frame lost), false hits, and hit pixels whose surface lies more than the budget away from level 0's (the
depth difference across level 0's normal, over a pixel at that depth). Also records the frame's own report
(`lod_error` of --stats: max and p99 in pixels, hit pixels by level). Ratios are per view, auto over level 0,
measured back to back on the same machine.

    /usr/bin/python3 bench/lod.py build/isowave [--views 4] [--repeat 5] [--fixed-levels 1,2,3,4]
                                                [--out bench/results/lod.json]
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
FOOT = SHARED / "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz"


def scenes():
    return [
        # The target scene: the 256³ foot, degree 3, iso 40, 512×384, an orbit at the front view's distance.
        {"name": "foot_256_d3", "volume": [str(FOOT)], "iso": "40", "size": "512x384", "centre": 127.5,
         "radius": 853.1, "fovy": 30, "height": 127.5},
        # A smooth field, where coarse levels are close to level 0: the synthetic torus at 128³.
        {"name": "torus_128_d3", "volume": ["synth:torus:128"], "iso": None, "size": "512x384", "centre": 63.5,
         "radius": 330.0, "fovy": 30, "height": 90.0},
    ]


def render(binary, sc, eye, level_args, repeat, tmp, tag):
    depth, normals, stats = (os.path.join(tmp, f"{tag}.{e}") for e in ("depth.npy", "normals.npy", "json"))
    c = sc["centre"]
    cmd = [binary, "render", *sc["volume"], "--degree", "3", "--size", sc["size"], "--fovy", str(sc["fovy"]),
           "--eye", ",".join(f"{v:.4f}" for v in eye), "--target", f"{c},{c},{c}", "--repeat", str(repeat),
           "--out", os.path.join(tmp, f"{tag}.png"), "--depth", depth, "--normals", normals, "--stats", stats,
           *level_args]
    if sc["iso"] is not None:
        cmd += ["--iso", sc["iso"]]
    subprocess.run(cmd, check=True, capture_output=True)
    return np.load(depth), np.load(normals), json.load(open(stats))


def compare(exact_depth, exact_normals, depth, budget, sc, eye):
    """Holes, false hits and over-budget pixels of `depth` against level 0's."""
    h, w = exact_depth.shape
    he, hl = np.isfinite(exact_depth), np.isfinite(depth)
    both = he & hl
    c = np.array([sc["centre"]] * 3)
    f = c - np.array(eye)
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    tan_half = math.tan(math.radians(sc["fovy"]) / 2)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    # CONVENTIONS §4: pixel centres, row 0 at the top.
    px = (2 * (xs + 0.5) / w - 1) * tan_half * w / h
    py = (1 - 2 * (ys + 0.5) / h) * tan_half
    d = f[None, None, :] + px[..., None] * r[None, None, :] + py[..., None] * u[None, None, :]
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    cos_theta = d @ f
    across = np.abs(np.where(both, depth - exact_depth, 0)) * np.abs(np.sum(d * exact_normals, axis=2))
    pixel = np.where(both, exact_depth, 1) * 2 * tan_half / h * cos_theta ** 2
    off = across / pixel
    over = both & (off > budget) if math.isfinite(budget) else np.zeros_like(both)
    ref = int(he.sum())
    return {"reference_hits": ref, "holes": int((he & ~hl).sum()), "false_hits": int((~he & hl).sum()),
            "over_budget": int(over.sum()),
            "over_budget_or_hole_share": float(((he & ~hl).sum() + over.sum()) / max(ref, 1)),
            "measured_p99_px": float(np.percentile(off[both], 99)) if both.any() else 0.0,
            "measured_max_px": float(off[both].max()) if both.any() else 0.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary")
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--budgets", default="0.5,2")
    ap.add_argument("--lod-bias", default="1")
    # Whole frames at one coarse level, held to the first budget like an auto frame: the share of hits each level
    # alone renders within it, measured against level 0, and what that level costs, bound what any choice of
    # levels per pixel could gain here (the auto level's bounds are conservative; these are the true distances).
    ap.add_argument("--fixed-levels", default="", help="e.g. 1,2,3,4")
    ap.add_argument("--out", default=str(ROOT / "bench/results/lod.json"))
    a = ap.parse_args()
    budgets = [float(b) for b in a.budgets.split(",")]
    modes = [("level0", ["--level", "0"], 0.0)]
    modes += [(f"auto_{b:g}px", ["--level", "auto", "--lod-pixels", f"{b:g}", "--lod-bias", a.lod_bias], b) for b in budgets]
    try:
        fixed = sorted({int(k) for k in a.fixed_levels.split(",") if k.strip()})
    except ValueError:
        sys.exit(f"lod.py: --fixed-levels takes level numbers like 1,2,3 (got {a.fixed_levels!r})")
    if any(k < 1 for k in fixed):
        sys.exit("lod.py: --fixed-levels are coarse levels, 1 and up (level 0 is always rendered)")
    modes += [(f"level{k}", ["--level", str(k)], budgets[0]) for k in fixed]
    modes += [("fastest", ["--level", "auto", "--lod-pixels", "fastest", "--lod-bias", a.lod_bias], math.inf)]
    report = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "repeat": a.repeat, "lod_bias": a.lod_bias,
              "scenes": []}
    with tempfile.TemporaryDirectory() as tmp:
        for sc in scenes():
            rows = {m[0]: [] for m in modes}
            for v in range(a.views):
                phi = 2 * math.pi * v / a.views
                c = sc["centre"]
                eye = [c + sc["radius"] * math.sin(phi), c - sc["radius"] * math.cos(phi), sc["height"]]
                exact = None
                for name, args, budget in modes:
                    depth, normals, st = render(a.binary, sc, eye, args, a.repeat, tmp, name)
                    row = {"view": v, "frame_ms": st["frame_ms"]["median"], "lod_error": st["lod_error"],
                           "hit_pixels": st["hit_pixels"], "start_level": st["level"]}
                    if exact is None:
                        exact = (depth, normals)
                    else:
                        row.update(compare(exact[0], exact[1], depth, budget, sc, eye))
                    rows[name].append(row)
                print(sc["name"], "view", v, {k: round(r[-1]["frame_ms"], 1) for k, r in rows.items()}, file=sys.stderr)
            summary = {}
            for name, _, _ in modes:
                ratios = [r["frame_ms"] / e["frame_ms"] for r, e in zip(rows[name], rows["level0"])]
                summary[name] = {"frame_ms_median": statistics.median(r["frame_ms"] for r in rows[name]),
                                 "speedup_vs_level0_median": statistics.median(1 / x for x in ratios),
                                 "speedup_range": [min(1 / x for x in ratios), max(1 / x for x in ratios)]}
                if name != "level0":
                    for key in ("holes", "false_hits", "over_budget", "reference_hits"):
                        summary[name][key] = sum(r[key] for r in rows[name])
                    summary[name]["over_budget_or_hole_share"] = (summary[name]["holes"] + summary[name]["over_budget"]) / max(summary[name]["reference_hits"], 1)
                    auto = name.startswith("auto")  # fixed levels and "fastest" report no bound
                    summary[name]["reported_max_px"] = max((r["lod_error"]["max_px"] or 0) for r in rows[name]) if auto else None
                    levels = np.sum([r["lod_error"]["hit_pixels_by_level"] for r in rows[name]], axis=0)
                    summary[name]["hit_pixels_by_level"] = levels.tolist()
            report["scenes"].append({"scene": sc["name"], "summary": summary, "views": rows})
            print(json.dumps({sc["name"]: summary}, indent=1), file=sys.stderr)
    Path(a.out).write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
