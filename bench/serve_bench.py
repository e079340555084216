#!/usr/bin/python3
"""Benchmarks of `isowave serve` over localhost (issue 7 §8), with a real WebSocket client.

Starts its own server per scenario, measures, prints a markdown table and writes serve.json to --out (default
out/bench; the committed figures are in bench/results).
Every figure is a median over repeated frames with its spread (min–max or p10–p90), measured on this machine.

  /usr/bin/python3 bench/serve_bench.py [--bin build/isowave] [--out bench/results] [--quick]

Scenarios:
  roundtrip   512×512 still frames of the default dataset: client round trip against the server's render time
  isovalue    an isovalue change to its new frame, 256³ foot, degree 3, 800×600 (nothing is rebuilt)
  jpeg        1920×1080 still frames at q80: the server's encode time on one encoder thread, and its share
  sessions16  16 concurrent interactive sessions: fps per session, spread against the mean, server RSS
  interactive interactive 1920×1080 frames at the default interactive settings: bytes per frame
"""
import argparse
import asyncio
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request

import websockets

SERVE_ARGS = []  # --serve-arg: appended to every server's command line
# The shared data folder: $ISO_SHARED_DIR, else ../shared beside the checkout (run from the repository root).
SHARED = os.environ.get("ISO_SHARED_DIR", "../shared")
FOOT = os.path.join(SHARED, "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz")
HEAD = "/usr/share/mricron/templates/ch2.nii.gz"
VTK_PEER_ISO_CHANGE_MS = 845  # flying edges + upload + render, measured on this machine kind (issue 7)


class Server:
    """`isowave serve` on an ephemeral port; stopped (SIGTERM, then SIGKILL) on exit."""

    def __init__(self, binary, datasets, extra=()):
        self.dir = tempfile.mkdtemp(prefix="isowave-bench-")
        self.port_file = os.path.join(self.dir, "port")
        args = [binary, "serve", "--listen", "127.0.0.1:0", "--port-file", self.port_file, "--log-level", "warn"]
        for d in datasets:
            args += ["--dataset", d]
        self.proc = subprocess.Popen(args + list(extra) + SERVE_ARGS, stdout=subprocess.DEVNULL, stderr=open(os.path.join(self.dir, "log"), "w"))
        deadline = time.time() + 30
        while not os.path.exists(self.port_file):
            if self.proc.poll() is not None or time.time() > deadline:
                raise RuntimeError("server did not start: " + open(os.path.join(self.dir, "log")).read())
            time.sleep(0.05)
        self.port = int(open(self.port_file).read())
        self.url = f"http://127.0.0.1:{self.port}"

    def rss_bytes(self):
        for line in open(f"/proc/{self.proc.pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
        return 0

    def metrics(self):
        return urllib.request.urlopen(self.url + "/metrics").read().decode()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def datasets(url):
    return {d["name"]: d for d in json.load(urllib.request.urlopen(url + "/api/datasets"))["datasets"]}


def three_quarter_camera(info, width, height, fovy=40.0):
    """The camera `isowave render` frames a volume with (render_setup.cpp default_camera)."""
    hi = info["extent"]
    target = [h * 0.5 for h in hi]
    radius = 0.5 * math.sqrt(sum(h * h for h in hi))
    half_v = math.radians(fovy) / 2
    half_h = math.atan(math.tan(half_v) * width / height)
    dist = radius / math.sin(min(half_v, half_h)) * 1.02
    d = [0.6, 1.0, 0.4]
    n = math.sqrt(sum(x * x for x in d))
    eye = [t + x / n * dist for t, x in zip(target, d)]
    return {"eye": eye, "target": target, "up": [0, 0, 1], "fovy": fovy}


def unpack(message):
    n = struct.unpack("<I", message[:4])[0]
    return json.loads(message[4:4 + n]), message[4 + n:]


async def next_frame(ws, want_id=None, quality=None, timeout=60):
    while True:
        m = await asyncio.wait_for(ws.recv(), timeout)
        if isinstance(m, str):
            j = json.loads(m)
            if j.get("type") == "error":
                raise RuntimeError(f"server error: {j}")
            continue
        h, jpeg = unpack(m)
        if (want_id is None or h["id"] == want_id) and (quality is None or h["quality"] == quality):
            return h, jpeg


def summary(xs):
    xs = sorted(xs)
    q = lambda p: xs[min(len(xs) - 1, max(0, int(round(p * (len(xs) - 1)))))]
    return {"median": statistics.median(xs), "min": xs[0], "max": xs[-1], "p10": q(0.1), "p90": q(0.9), "n": len(xs)}


async def still_round_trips(url, dataset, camera, size, n, iso=None, jpeg_quality=90, vary_iso=None):
    rtts, renders, encodes, totals, bytes_ = [], [], [], [], []
    async with websockets.connect(url.replace("http", "ws") + "/ws?dataset=" + dataset, max_size=None) as ws:
        await ws.recv()  # hello
        for i in range(n + 1):  # one warm-up frame
            req = {"type": "render", "id": i + 1, "camera": camera, "width": size[0], "height": size[1],
                   "quality": "still", "jpeg_quality": jpeg_quality, "level": 0, "degree": 3}
            if iso is not None:
                v = iso if vary_iso is None else vary_iso(i)
                req["iso"] = [{"value": v, "color": [0.9, 0.8, 0.7]}]
            t0 = time.perf_counter()
            await ws.send(json.dumps(req))
            h, jpeg = await next_frame(ws, want_id=i + 1)
            rtt = (time.perf_counter() - t0) * 1e3
            if i == 0:
                continue
            rtts.append(rtt)
            renders.append(h["render_ms"])
            encodes.append(h["encode_ms"])
            totals.append(rtt - h["render_ms"])
            bytes_.append(h["bytes"])
    return {"rtt_ms": summary(rtts), "render_ms": summary(renders), "encode_ms": summary(encodes),
            "rtt_minus_render_ms": summary(totals), "bytes": summary(bytes_)}


async def interactive_session(url, dataset, camera, size, seconds, counts, sizes, idx, start_evt):
    """Keeps one interactive request in flight: the next is sent when a frame arrives (a dragging client)."""
    async with websockets.connect(url.replace("http", "ws") + "/ws?dataset=" + dataset, max_size=None) as ws:
        await ws.recv()
        await start_evt.wait()
        end = time.perf_counter() + seconds
        i = 0
        angle = idx * 0.3
        while time.perf_counter() < end:
            i += 1
            angle += 0.02
            cam = dict(camera)
            r = math.dist(camera["eye"][:2], camera["target"][:2])
            cam["eye"] = [camera["target"][0] + r * math.cos(angle), camera["target"][1] + r * math.sin(angle), camera["eye"][2]]
            await ws.send(json.dumps({"type": "render", "id": i, "camera": cam, "width": size[0], "height": size[1],
                                      "quality": "interactive", "degree": 3}))
            h, _ = await next_frame(ws, want_id=i, quality="interactive")
            counts[idx] += 1
            sizes.append(h["bytes"])


async def run_sessions(url, dataset, camera, size, sessions, seconds):
    counts = [0] * sessions
    sizes = []
    start = asyncio.Event()
    tasks = [asyncio.create_task(interactive_session(url, dataset, camera, size, seconds, counts, sizes, i, start))
             for i in range(sessions)]
    await asyncio.sleep(1.0)  # every session connected
    start.set()
    await asyncio.gather(*tasks)
    return counts, sizes


def dataset_bytes(metrics_text):
    total = 0
    for line in metrics_text.splitlines():
        if line.startswith("isowave_dataset_resident_bytes{"):
            total += int(line.split()[-1])
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default="build/isowave")
    ap.add_argument("--out", default="out/bench")  # bench/results holds the committed figures
    ap.add_argument("--quick", action="store_true", help="fewer frames (a smoke run, not for the README)")
    ap.add_argument("--only", default="", help="comma-separated scenarios")
    ap.add_argument("--serve-arg", action="append", default=[],
                    help="an extra argument for every server (repeat: --serve-arg=--backend --serve-arg=cuda)")
    a = ap.parse_args()
    SERVE_ARGS.extend(a.serve_arg)
    n = 8 if a.quick else 30
    only = set(a.only.split(",")) if a.only else None
    want = lambda s: only is None or s in only
    results = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "frames": n}

    if want("roundtrip") or want("jpeg") or want("interactive") or want("sessions16"):
        with Server(a.bin, [f"head={HEAD},preload=3"]) as srv:
            info = datasets(srv.url)["head"]
            while 3 not in datasets(srv.url)["head"]["degrees_built"]:
                time.sleep(0.2)
            if want("roundtrip"):
                cam = three_quarter_camera(info, 512, 512)
                results["roundtrip"] = asyncio.run(still_round_trips(srv.url, "head", cam, (512, 512), n, iso=60))
            if want("jpeg"):
                cam = three_quarter_camera(info, 1920, 1080)
                results["jpeg"] = asyncio.run(still_round_trips(srv.url, "head", cam, (1920, 1080), max(5, n // 3),
                                                                iso=60, jpeg_quality=80))
            if want("interactive"):
                cam = three_quarter_camera(info, 1920, 1080)
                counts, sizes = asyncio.run(run_sessions(srv.url, "head", cam, (1920, 1080), 1, 6 if a.quick else 10))
                results["interactive_1080p"] = {"frames": counts[0], "bytes": summary(sizes)}
            if want("sessions16"):
                cam = three_quarter_camera(info, 800, 600)
                before = srv.rss_bytes()
                counts, sizes = asyncio.run(run_sessions(srv.url, "head", cam, (800, 600), 16, 8 if a.quick else 20))
                rss = srv.rss_bytes()
                trees = dataset_bytes(srv.metrics())
                mean = statistics.mean(counts)
                secs = 8 if a.quick else 20
                results["sessions16"] = {
                    "frames_per_session": counts, "fps_mean": mean / secs, "fps_min": min(counts) / secs,
                    "fps_max": max(counts) / secs, "max_deviation": max(abs(c - mean) / mean for c in counts),
                    "rss_before_bytes": before, "rss_bytes": rss, "trees_and_volumes_bytes": trees,
                    "rss_over_trees_bytes": rss - trees}

    if want("isovalue") and os.path.exists(FOOT):
        with Server(a.bin, [f"foot={FOOT},preload=3"]) as srv:
            while 3 not in datasets(srv.url)["foot"]["degrees_built"]:
                time.sleep(0.2)
            info = datasets(srv.url)["foot"]
            cam = three_quarter_camera(info, 800, 600)
            # Alternate between two isovalues: each frame is an isovalue change.
            r = asyncio.run(still_round_trips(srv.url, "foot", cam, (800, 600), n, iso=40,
                                              vary_iso=lambda i: 40 if i % 2 == 0 else 80))
            r["vtk_peer_ms"] = VTK_PEER_ISO_CHANGE_MS
            results["isovalue"] = r

    os.makedirs(a.out, exist_ok=True)
    name = "serve_quick.json" if a.quick else "serve.json"
    with open(os.path.join(a.out, name), "w") as f:
        json.dump(results, f, indent=1)
    print_table(results)


def print_table(r):
    f = lambda s, k="median": f"{s[k]:.1f}"
    rows = []
    if "roundtrip" in r:
        x = r["roundtrip"]
        rows.append(("WebSocket round trip, 512×512 still, head (ms)", f"{f(x['rtt_ms'])} (p10–p90 {f(x['rtt_ms'],'p10')}–{f(x['rtt_ms'],'p90')})",
                     f"render {f(x['render_ms'])} + encode {f(x['encode_ms'])}; round trip − render {f(x['rtt_minus_render_ms'])}", "≤ render + 5 ms"))
    if "isovalue" in r:
        x = r["isovalue"]
        rows.append(("isovalue change → new frame, 256³ foot, d3, 800×600 (ms)", f"{f(x['rtt_ms'])} (p10–p90 {f(x['rtt_ms'],'p10')}–{f(x['rtt_ms'],'p90')})",
                     f"render {f(x['render_ms'])}; − render {f(x['rtt_minus_render_ms'])}; VTK peer {x['vtk_peer_ms']} ms", "≤ frame + 10 ms"))
    if "jpeg" in r:
        x = r["jpeg"]
        share = x["encode_ms"]["median"] / (x["render_ms"]["median"] + x["encode_ms"]["median"])
        rows.append(("JPEG encode 1920×1080 q80, one encoder thread (ms)", f"{x['encode_ms']['median']:.2f} ({x['encode_ms']['min']:.2f}–{x['encode_ms']['max']:.2f})",
                     f"{share:.1%} of render+encode; {x['bytes']['median'] / 1024:.0f} KB", "≤ 5 ms"))
    if "sessions16" in r:
        x = r["sessions16"]
        rows.append(("16 interactive sessions, 800×600 (fps per session)", f"{x['fps_mean']:.2f} ({x['fps_min']:.2f}–{x['fps_max']:.2f})",
                     f"max deviation {x['max_deviation']:.1%}; RSS {x['rss_bytes'] / 2**20:.0f} MiB = trees+volume {x['trees_and_volumes_bytes'] / 2**20:.0f} MiB + {x['rss_over_trees_bytes'] / 2**20:.0f} MiB",
                     "±25%; ≤ trees + 64 MiB"))
    if "interactive_1080p" in r:
        x = r["interactive_1080p"]
        rows.append(("interactive 1920×1080 frame (KB)", f"{x['bytes']['median'] / 1024:.1f} (max {x['bytes']['max'] / 1024:.1f})",
                     f"{x['frames']} frames", "≤ 40 KB"))
    print("| benchmark | median (spread) | detail | target |")
    print("|---|--:|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    sys.exit(main())
