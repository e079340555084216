#!/usr/bin/python3
"""Issue 22's most expensive valid request against another session's frames (one run, by hand).

A victim renders 256x192 stills of a 64^3 sphere over HTTP back to back; an attacker posts, one after the
other, two 4096x4096 (16 MP) stills of a 128^3 Marschner-Lobb field at degree 3: at level 0, then the costliest
auto level the protocol allows (lod_bias 100: every tile starts at the coarsest level; lod_pixels 1e-9: every
ray refines through every level). Victim latency median/p95/max before and during each, and each attacker
frame's render time.

    /usr/bin/python3 bench/lod_expensive.py [build/isowave]
"""
import statistics, subprocess, sys, threading, time, socket
sys.path.insert(0, "proto/clients/python")
import isowave_client

BIN = sys.argv[1] if len(sys.argv) > 1 else "build/isowave"


def free_port():
    s = socket.socket(); s.bind(("127.0.0.1", 0)); p = s.getsockname()[1]; s.close(); return p


def q(values, p):
    return sorted(values)[int(p * (len(values) - 1))]


port = free_port()
srv = subprocess.Popen([BIN, "serve", "--listen", f"127.0.0.1:{port}", "--dataset", "small=synth:sphere:64",
                        "--dataset", "big=synth:marschner-lobb:128"],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    url = f"http://127.0.0.1:{port}"
    c = isowave_client.Client(url, timeout=300)
    for _ in range(300):
        try:
            if c.health().get("state") == "ready": break
        except Exception: pass
        time.sleep(0.1)
    victim_cam = {"eye": [130, -90, 80], "target": [31.5, 31.5, 31.5], "up": [0, 0, 1]}
    c.render("small", victim_cam, [{"value": 900}], 256, 192)  # warm: the tree is built
    big_iso = [{"value": 0.5}]
    c.render("big", None, big_iso, 64, 64, degree=3)

    def victim(seconds):
        v = isowave_client.Client(url, timeout=300)
        t_end, lat = time.time() + seconds, []
        while time.time() < t_end:
            t0 = time.perf_counter(); v.render("small", victim_cam, [{"value": 900}], 256, 192)
            lat.append((time.perf_counter() - t0) * 1e3)
        return lat

    rows = [("before", victim(8), None)]
    for name, opts in (("level 0", {"level": 0}),
                       ("auto, lod_bias 100, lod_pixels 1e-9", {"level": "auto", "lod_bias": 100, "lod_pixels": 1e-9})):
        result = {}

        def attacker():
            a = isowave_client.Client(url, timeout=600)
            t0 = time.perf_counter()
            try:
                a.render("big", None, big_iso, 4096, 4096, degree=3, **opts)
                h = a.last_headers
                result["v"] = ("ok", (time.perf_counter() - t0) * 1e3,
                               {k: h.get(k) for k in ("x-isowave-render-ms", "x-isowave-lod")})
            except isowave_client.IsowaveError as e:
                result["v"] = (e.code, (time.perf_counter() - t0) * 1e3, e.message)

        th = threading.Thread(target=attacker); th.start()
        during = victim(1)
        while th.is_alive():
            during += victim(1)
        th.join()
        rows.append((name, during, result["v"]))
    for name, lat, att in rows:
        print(f"victim {'during ' + name if att else name}: {len(lat)} frames, median {statistics.median(lat):.1f} ms, "
              f"p95 {q(lat, 0.95):.1f} ms, max {max(lat):.1f} ms")
        if att:
            print(f"  attacker {name}: {att[0]} after {att[1]:.0f} ms {att[2]}")
finally:
    srv.terminate(); srv.wait(10)
