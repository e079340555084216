#!/usr/bin/python3
"""End-to-end still frames through the server on the GPU (issue 10's target: a 1080p still, render + readback +
JPEG, in at most 25 ms): starts `isowave serve --backend cuda` on the 256³ foot with its degree-3 tree preloaded,
waits until it answers, POSTs one warm-up and then --frames 1920×1080 stills to /api/render, and prints one JSON
object: the client's wall time per request and the server's render and encode figures (X-Isowave-* headers),
median and p90. Standard library only (the GPU image has Python but maybe not numpy).

  serve_still.py --bin ISOWAVE --shared DIR [--frames 15] [--web-root web] [--log FILE]
Exit status: 0 with the figures, 1 when the server did not start or a frame failed (its log is printed).
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

FOOT = "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz"


def percentile(values, q):
    v = sorted(values)
    return v[max(0, min(len(v) - 1, int(-(-q * len(v) // 1)) - 1))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--shared", required=True)
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--web-root", default="web")
    ap.add_argument("--start-timeout", type=float, default=60)
    ap.add_argument("--log", help="where the server's log goes (default: a temporary folder)")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="iso-serve-still-")
    port_file = os.path.join(tmp, "port")
    log_path = a.log or os.path.join(tmp, "serve.log")
    cmd = [a.bin, "serve", "--backend", "cuda", "--listen", "127.0.0.1:0", "--port-file", port_file,
           "--web-root", a.web_root, "--dataset", f"foot={os.path.join(a.shared, FOOT)},preload=3"]
    with open(log_path, "w") as log:
        server = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.time() + a.start_timeout
        base = None
        while time.time() < deadline and server.poll() is None:
            if base is None and os.path.exists(port_file) and open(port_file).read().strip():
                base = f"http://127.0.0.1:{open(port_file).read().strip()}"
            if base:
                try:
                    with urllib.request.urlopen(base + "/api/datasets", timeout=5) as r:
                        if r.status == 200:
                            break
                except (urllib.error.URLError, OSError):
                    pass
            time.sleep(0.2)
        else:
            print(open(log_path).read()[-4000:], file=sys.stderr)
            print(json.dumps({"error": "the server did not start", "exit": server.poll()}))
            return 1
        body = json.dumps({"dataset": "foot", "camera": {"eye": [127.5, -486.9, 216.8], "target": [127.5, 127.5, 127.5],
                                                         "up": [0, 0, 1], "fovy": 40},
                           "iso": [{"value": 40}], "width": 1920, "height": 1080, "quality": "still"}).encode()
        wall, render, encode, sizes = [], [], [], []
        for i in range(a.frames + 1):
            req = urllib.request.Request(base + "/api/render", data=body, method="POST",
                                         headers={"Content-Type": "application/json"})
            t0 = time.perf_counter()
            with urllib.request.urlopen(req, timeout=30) as r:
                jpeg = r.read()
                headers = r.headers
            ms = (time.perf_counter() - t0) * 1e3
            if not jpeg.startswith(b"\xff\xd8"):
                raise RuntimeError("the answer is not a JPEG")
            if i == 0:
                continue  # the warm-up: the tree's upload to the device
            wall.append(ms)
            render.append(float(headers.get("X-Isowave-Render-Ms", "nan")))
            encode.append(float(headers.get("X-Isowave-Encode-Ms", "nan")))
            sizes.append(len(jpeg))
        out = {"frames": a.frames, "size": "1920x1080", "dataset": "foot256", "degree": 3,
               "wall_median_ms": percentile(wall, 0.5), "wall_p90_ms": percentile(wall, 0.9),
               "render_median_ms": percentile(render, 0.5), "encode_median_ms": percentile(encode, 0.5),
               "jpeg_bytes_median": percentile(sizes, 0.5), "target_ms": 25.0}
        print(json.dumps(out))
        return 0
    except Exception as e:  # noqa: BLE001 - reported with the server's log, which says more
        print(open(log_path).read()[-4000:], file=sys.stderr)
        print(json.dumps({"error": str(e)}))
        return 1
    finally:
        if server.poll() is None:
            server.send_signal(signal.SIGTERM)
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()


if __name__ == "__main__":
    sys.exit(main())
