#!/usr/bin/python3
"""Interactive pacing by detail (issue 22, server/include/iso/server/pacing.h) on a real `isowave serve`.

A drag: one WebSocket client sends interactive requests one after another (each once the frame before it came),
the camera turning 3° a frame around the scene, with --pace-detail on and off, for requests at level 0 and at
the default auto level (lod_pixels 0.5). Reports, over the frames after the first `--warmup`, the detail options
the server chose (frames each, exploration frames included), and medians of the ratio, render ms, encode ms,
the lod p99 the frames reported and the pacer's error model hypot(0.5, p99) / ratio in requested pixels.

    /usr/bin/python3 bench/pacing.py [--bin build/isowave] [--scenes foot,torus] [--frames 80] [--warmup 10]
        [--rounds 3] [--size 800x600] [--budget-ms 40] [--out out/pacing.json]

Each drag starts a new session (the pacer starts afresh); the two servers' drags take turns, round after round.
"""
import argparse
import json
import math
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "reliability"))
sys.path.insert(0, str(ROOT / "proto" / "clients" / "python"))
SHARED = Path(os.environ.get("ISO_SHARED_DIR", ROOT.parent / "shared"))
FOOT = SHARED / "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz"
EMBRYO = SHARED / "data/lossless/vtk_embryo_256x256x256_uint8.raw.gz"

SCENES = {
    # The scene (bench/lod.py): the 256³ foot, degree 3, iso 40, at the front view's distance.
    "foot": {"spec": f"foot={FOOT},preload=3", "iso": 40, "centre": 127.5, "radius": 853.1, "fovy": 30,
             "height": 127.5},
    # The same from three times as far: a pixel spans several voxels, so coarse levels have room.
    "foot_far": {"spec": f"foot_far={FOOT},preload=3", "iso": 40, "centre": 127.5, "radius": 2559.3, "fovy": 30,
                 "height": 127.5},
    "embryo": {"spec": f"embryo={EMBRYO},preload=3", "iso": None, "centre": 127.5, "radius": 700.0, "fovy": 30,
               "height": 160.0},
    # A smooth field: the synthetic torus at 128³ (bench/lod.py's second scene).
    "torus": {"spec": "torus=synth:torus:128,preload=3", "iso": None, "centre": 63.5, "radius": 330.0, "fovy": 30,
              "height": 90.0},
}


def camera(sc, i):
    a = math.radians(20 + 3 * i)
    c, r = sc["centre"], sc["radius"]
    return {"eye": [c + r * math.cos(a), c + r * math.sin(a), sc["height"]], "target": [c, c, c], "up": [0, 0, 1],
            "fovy": sc["fovy"]}


def med(values):
    return round(statistics.median(values), 3) if values else None


def drag(client, name, sc, frames, width, height, fields):
    out = []
    with client.ws_session(name, timeout=120, reconnect_for=0) as s:
        for i in range(frames):
            h, _ = s.render(camera=camera(sc, i), iso=sc["iso"], width=width, height=height, quality="interactive",
                            **fields)
            out.append(h)
    return out


def summary(headers):
    def model(h):
        p99 = h["lod"]["p99_px"]
        return math.hypot(0.5, p99 if p99 is not None else math.inf) / h["ratio"]

    rows = {"frames": len(headers), "by_detail": {},
            "ratio": med([h["ratio"] for h in headers]),
            "render_ms": med([h["render_ms"] for h in headers]),
            "frame_ms": med([h["render_ms"] + h["encode_ms"] for h in headers]),
            "model_error_px": med([model(h) for h in headers])}
    for d in ("requested", "auto_2px", "fastest"):
        hs = [h for h in headers if h["detail"] == d]
        if not hs:
            continue
        p99 = [h["lod"]["p99_px"] for h in hs if h["lod"]["bounded"]]
        rows["by_detail"][d] = {"frames": len(hs), "ratio": med([h["ratio"] for h in hs]),
                                "render_ms": med([h["render_ms"] for h in hs]),
                                "encode_ms": med([h["encode_ms"] for h in hs]),
                                "render_us_per_px": med([1e3 * h["render_ms"] / (h["width"] * h["height"]) for h in hs]),
                                "lod_p99_px": med(p99), "lod_max_px": med([h["lod"]["max_px"] for h in hs
                                                                           if h["lod"]["bounded"]]),
                                "model_error_px": med([model(h) for h in hs])}
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=str(ROOT / "build" / "isowave"))
    ap.add_argument("--scenes", default="foot")
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--budget-ms", type=int, default=40)
    ap.add_argument("--out")
    a = ap.parse_args()
    os.environ["ISOWAVE_BIN"] = a.bin
    from common import Server  # noqa: E402  (reads ISOWAVE_BIN)
    import isowave_client  # noqa: E402

    width, height = (int(v) for v in a.size.split("x"))
    load_start = os.getloadavg()
    results = []
    requests = (("level 0", {"level": 0}), ("auto 0.5 px", {}))
    for name in a.scenes.split(","):
        sc = SCENES[name]
        # Both servers up at once (one renders at a time: the drags take turns), the drags interleaved round after
        # round, so that a change in the machine's load falls on both settings alike.
        servers = {p: Server("--frame-budget-ms", str(a.budget_ms), "--pace-detail", p, datasets=(sc["spec"],),
                             start_timeout=600) for p in ("on", "off")}
        try:
            clients = {p: isowave_client.Client(f"http://127.0.0.1:{s.port}", timeout=120) for p, s in servers.items()}
            frames = {(p, label): [] for p in servers for label, _ in requests}
            for r in range(a.rounds):
                for label, fields in requests:
                    for p in servers:
                        headers = drag(clients[p], name, sc, a.frames, width, height, fields)[a.warmup:]
                        frames[(p, label)] += headers
                        row = {"scene": name, "round": r, "pace_detail": p, "request": label, **summary(headers)}
                        print(json.dumps(row), flush=True)
            for (p, label), headers in frames.items():
                row = {"scene": name, "round": "all", "pace_detail": p, "request": label, **summary(headers)}
                results.append(row)
                print(json.dumps(row), flush=True)
        finally:
            for s in servers.values():
                s.stop()
    if a.out:
        # The machine is named as bench/results/lod.json names it; the load average says whether it was shared.
        doc = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "size": a.size, "budget_ms": a.budget_ms,
               "frames": a.frames, "warmup": a.warmup, "rounds": a.rounds,
               "loadavg_start": [round(v, 2) for v in load_start],
               "loadavg_end": [round(v, 2) for v in os.getloadavg()], "rows": results}
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
