#!/usr/bin/python3
"""What the requests this round opened up cost a session that renders: a WebSocket session renders 320x240 stills
of one of 12 datasets back to back, alone, then while 4 clients flood GET /api/health (open to anyone, and it
now lists the resident trees), against the same flood of a static 404 (what any request costs, the flooding
clients sharing the cores included), then while 4 clients flood POST /api/admin/drain with wrong tokens (throttled
after --max-auth-failures). Prints the session's median and p95 frame time in each phase, with the flood's
request rate, as JSON lines.

    bench/health_flood.py [--seconds 8]
"""
import argparse
import http.client
import json
import os
import statistics
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "reliability"))
sys.path.insert(0, os.path.join(HERE, "..", "proto", "clients", "python"))
from common import Server  # noqa: E402
import isowave_client as ic  # noqa: E402

CAMERA = {"eye": [120, -90, 80], "target": [23.5, 23.5, 23.5], "up": [0, 0, 1], "fovy": 30}


def flood(port, method, path, headers, stop, counts, i):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    while not stop.is_set():
        conn.request(method, path, headers=headers)
        conn.getresponse().read()
        counts[i] += 1


def phase(server, seconds, method=None, path=None, headers=None):
    stop = threading.Event()
    counts = [0] * 4
    threads = [threading.Thread(target=flood, args=(server.port, method, path, headers or {}, stop, counts, i),
                                daemon=True) for i in range(4)] if method else []
    for t in threads:
        t.start()
    times = []
    with ic.Client(f"http://127.0.0.1:{server.port}").ws_session("d01", reconnect_for=0) as s:
        s.render(camera=CAMERA, iso=300, width=320, height=240)
        t_end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < t_end:
            cam = dict(CAMERA, eye=[120 + (k % 9) * 0.01, -90, 80])
            t = time.perf_counter()
            s.render(camera=cam, iso=300, width=320, height=240)
            times.append((time.perf_counter() - t) * 1e3)
            k += 1
            time.sleep(0.01)  # under --max-request-rate
    stop.set()
    for t in threads:
        t.join(10)
    times.sort()
    return {"frames": len(times), "median_ms": round(statistics.median(times), 2),
            "p95_ms": round(times[int(0.95 * (len(times) - 1))], 2), "flood_per_s": round(sum(counts) / seconds)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=8)
    args = p.parse_args()
    datasets = [f"d{i:02d}=synth:sphere:48,preload=3" for i in range(1, 13)]
    admin = _admin_file()
    server = Server("--admin-token-file", admin, datasets=datasets, log_level="warn", start_timeout=120)
    try:
        deadline = time.monotonic() + 120
        while server_health(server.port) != 200 and time.monotonic() < deadline:
            time.sleep(0.1)
        for name, kw in (("alone", {}),
                         # The cost of any HTTP request, with clients on the same cores: a static file's 404.
                         ("not_found_flood", dict(method="GET", path="/no-such-file")),
                         ("health_flood", dict(method="GET", path="/api/health")),
                         ("wrong_admin_tokens", dict(method="POST", path="/api/admin/drain",
                                                     headers={"Authorization": "Bearer wrong"}))):
            print(json.dumps({"bench": "health_flood", "phase": name, **phase(server, args.seconds, **kw)}), flush=True)
    finally:
        server.stop()
        os.unlink(admin)


def server_health(port):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request("GET", "/api/health")
    return conn.getresponse().status


def _admin_file():
    import tempfile
    f = tempfile.NamedTemporaryFile("w", delete=False, prefix="iso-admin-")
    f.write("the-admin-token\n")
    f.close()
    return f.name


if __name__ == "__main__":
    main()
