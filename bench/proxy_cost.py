#!/usr/bin/python3
"""What the proxy costs a round trip: deploy/cluster-local.sh (3 servers behind HAProxy or nginx over TLS), then the
same requests straight to the server that holds the dataset and through the proxy, interleaved, on kept-alive
connections: GET /api/health, a 64x48 HTTP render and a 64x48 WebSocket frame. Prints medians, p95 and the added
time (median of through - direct) with a bootstrap 95% interval, as one JSON line per kind.

    bench/proxy_cost.py [--proxy haproxy|nginx] [--n 400]
"""
import argparse
import http.client
import json
import os
import random
import ssl
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "deploy"))
from fleet import CAMERA, Fleet, percentile  # noqa: E402

BODY = json.dumps({"camera": CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48})


def bootstrap_ci(a, b, rounds=2000):
    """95% interval of median(a) - median(b) by resampling both."""
    diffs = sorted(statistics.median(random.choices(a, k=len(a))) - statistics.median(random.choices(b, k=len(b)))
                   for _ in range(rounds))
    return diffs[int(0.025 * rounds)], diffs[int(0.975 * rounds)]


def timed(conn, method, path, body=None, headers=None):
    t = time.perf_counter()
    conn.request(method, path, body=body, headers=headers or {})
    r = conn.getresponse()
    r.read()
    if r.status != 200:
        raise RuntimeError(f"{method} {path}: {r.status}")
    return (time.perf_counter() - t) * 1e3


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--proxy", default="haproxy")
    p.add_argument("--n", type=int, default=400)
    args = p.parse_args()
    fleet = Fleet(args.proxy, datasets=1)
    try:
        d = fleet.datasets[0]
        client = fleet.client()
        client.render(d, CAMERA, 300, 64, 48)
        home = fleet.instances[client.last_headers["x-isowave-instance"]]
        host, port = fleet.url.split("://")[1].split(":")
        direct = http.client.HTTPConnection("127.0.0.1", home["port"], timeout=10)
        proxied = http.client.HTTPSConnection("127.0.0.1", int(port), timeout=10,
                                              context=ssl.create_default_context(cafile=fleet.info["ca"]))
        ct = {"Content-Type": "application/json"}
        kinds = {
            "health": lambda c: timed(c, "GET", "/api/health"),
            "http_render_64x48": lambda c: timed(c, "POST", f"/api/render?dataset={d}", BODY, ct),
        }
        for kind, f in kinds.items():
            for _ in range(20):  # warm: connections, TLS session, the tree and the frame buffers
                f(direct), f(proxied)
            a, b = [], []
            for i in range(args.n):
                if i % 2:
                    a.append(f(direct)); b.append(f(proxied))
                else:
                    b.append(f(proxied)); a.append(f(direct))
            report(args.proxy, kind, a, b)
        # A WebSocket frame: render request to frame received, on one open session each way.
        direct_ws = ic_session(f"http://127.0.0.1:{home['port']}", d, None)
        proxied_ws = ic_session(fleet.url, d, fleet.ssl)
        a, b = [], []
        for i in range(args.n):
            for s, out in ((direct_ws, a), (proxied_ws, b)) if i % 2 else ((proxied_ws, b), (direct_ws, a)):
                cam = dict(CAMERA, eye=[80.0 + (i % 7) * 0.01, -60.0, 50.0])
                t = time.perf_counter()
                s.render(camera=cam, iso=300, width=64, height=48)
                out.append((time.perf_counter() - t) * 1e3)
                time.sleep(0.01)  # under the server's --max-request-rate (120 per second per session)
        report(args.proxy, "ws_frame_64x48", a, b)
        direct_ws.close()
        proxied_ws.close()
    finally:
        fleet.stop()


def ic_session(url, dataset, ctx):
    from fleet import ic
    return ic.Client(url, ssl_context=ctx).ws_session(dataset, timeout=30, reconnect_for=0)


def report(proxy, kind, direct, proxied):
    lo, hi = bootstrap_ci(proxied, direct)
    print(json.dumps({"bench": "proxy_cost", "proxy": proxy, "kind": kind, "n": len(direct),
                      "direct_median_ms": round(statistics.median(direct), 3),
                      "direct_p95_ms": round(percentile(direct, 0.95), 3),
                      "proxied_median_ms": round(statistics.median(proxied), 3),
                      "proxied_p95_ms": round(percentile(proxied, 0.95), 3),
                      "added_median_ms": round(statistics.median(proxied) - statistics.median(direct), 3),
                      "added_ci95_ms": [round(lo, 3), round(hi, 3)]}), flush=True)


if __name__ == "__main__":
    main()
