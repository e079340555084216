#!/usr/bin/python3
"""Issue 21's most expensive valid request against another session's frames (one run, by hand).

A victim renders 256x192 stills of a 64^3 sphere over HTTP back to back; an attacker posts the costliest
request the new fields allow at the default limits: a 4096x4096 (16 MP) still of a 128^3 sphere at degree 3,
four translucent surfaces, coloured by Gaussian curvature... then by a second dataset (a 128^3 ramp not yet
built at that degree: a tree build), six clip planes that keep everything (each ray pays the clip tests and
no traversal is saved). Victim latency median/p95/max before and during.
"""
import statistics, subprocess, sys, threading, time, socket
sys.path.insert(0, "proto/clients/python")
import isowave_client

def free_port():
    s = socket.socket(); s.bind(("127.0.0.1", 0)); p = s.getsockname()[1]; s.close(); return p

port = free_port()
srv = subprocess.Popen(["build/isowave", "serve", "--listen", f"127.0.0.1:{port}", "--dataset", "small=synth:sphere:64",
                        "--dataset", "big=synth:sphere:128", "--dataset", "ramp=synth:ramp:128"],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    c = isowave_client.Client(f"http://127.0.0.1:{port}", timeout=120)
    for _ in range(200):
        try:
            if c.health().get("state") == "ready": break
        except Exception: pass
        time.sleep(0.1)
    victim_cam = {"eye": [130, -90, 80], "target": [31.5, 31.5, 31.5], "up": [0, 0, 1]}
    c.render("small", victim_cam, [{"value": 900}], 256, 192)  # warm (tree built)
    c.render("big", None, [{"value": 1600}], 64, 64, degree=3)
    def victim(seconds):
        v = isowave_client.Client(f"http://127.0.0.1:{port}", timeout=120)
        t_end, lat = time.time() + seconds, []
        while time.time() < t_end:
            t0 = time.perf_counter(); v.render("small", victim_cam, [{"value": 900}], 256, 192); lat.append((time.perf_counter() - t0) * 1e3)
        return lat
    base = victim(8)
    planes = [(1, 0, 0, 1e4), (-1, 0, 0, 1e4), (0, 1, 0, 1e4), (0, -1, 0, 1e4), (0, 0, 1, 1e4), (0, 0, -1, 1e4)]
    isos = [{"value": v, "opacity": 0.3} for v in (400, 900, 1600, 2500)]
    results = {}
    stop = False
    def attacker():
        a = isowave_client.Client(f"http://127.0.0.1:{port}", timeout=300)
        for by, extra in (("gaussian_curvature", {}), ("second_dataset", {"second_dataset": "ramp"})):
            t0 = time.perf_counter()
            try:
                a.render("big", None, isos, 4096, 4096, degree=3, clip=planes, color_by=by, **extra)
                results[by] = ("ok", (time.perf_counter() - t0) * 1e3, dict(a.last_headers))
            except isowave_client.IsowaveError as e:
                results[by] = (e.code, (time.perf_counter() - t0) * 1e3, e.message)
    th = threading.Thread(target=attacker); th.start()
    during = victim(1); t0 = time.time()
    while th.is_alive():
        during += victim(1)
    th.join()
    q = lambda l, p: sorted(l)[int(p * (len(l) - 1))]
    for name, l in (("before", base), ("during", during)):
        print(f"victim {name}: {len(l)} frames, median {statistics.median(l):.1f} ms, p95 {q(l, 0.95):.1f} ms, max {max(l):.1f} ms")
    for by, (st, ms, h) in results.items():
        extra = {k: h.get(k) for k in ("x-isowave-render-ms", "x-isowave-bytes", "x-isowave-hit-pixels")} if st == "ok" else h
        print(f"attacker {by}: {st} after {ms:.0f} ms {extra}")
finally:
    srv.terminate(); srv.wait(10)
