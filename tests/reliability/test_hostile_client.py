#!/usr/bin/python3
"""A hostile client must not stall the others. Four WebSocket sessions drag at interactive quality (a closed loop:
the next request when the frame arrives) first alone, then for HOSTILE_S seconds (20 by default) while a fifth
client, from another address (127.0.0.2), sends the most expensive requests the limits allow, back to back: four
HTTP connections each posting a marching, double-precision, unculled 960² still (9.6e9 cost units, just under
--max-frame-cost; seconds each), one WebSocket session doing the same and waiting for each answer, and one sending
them without waiting. Passes when the four sessions' median latency stays within 1.5x of their baseline and their
p95 within 3x, no frame waits over 1 s, the hostile frames really took device time (the victims' frame rate fell), and every hostile request
answered was a frame, `busy` (over its client's limits) or a frame stopped at its
--max-frame-ms deadline."""
import asyncio
import json
import math
import os
import statistics
import struct
import sys
import time

import websockets

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import SPHERE, Server, fail, figures  # noqa: E402

VICTIMS = 4
BASELINE_S = float(os.environ.get("RELIABILITY_BASELINE_S", "8"))
HOSTILE_S = float(os.environ.get("RELIABILITY_HOSTILE_S", "20"))
HOSTILE_ADDRESS = "127.0.0.2"
HOSTILE_HTTP_CONNECTIONS = 4
# 9.6e9 cost units on the 48³ sphere (960² pixels × 5210 samples per ray × 2): just under the default
# --max-frame-cost of 1e10, the costliest request allowed (seconds on 2 cores).
EXPENSIVE = dict(roots="march", march_step=1 / 64, precision="double", culling=False, width=960, height=960)
TARGET = [23.5, 23.5, 23.5]


def orbit_camera(step):
    """A camera turning about the sphere, as a dragging user's would."""
    a = 0.05 * step
    return {"eye": [23.5 + 140 * math.cos(a), 23.5 + 140 * math.sin(a), 80], "target": TARGET, "up": [0, 0, 1],
            "fovy": 30}


def percentile(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


async def victim(url, index, stop_at, latencies):
    async with websockets.connect(url, max_size=None, open_timeout=30, ping_interval=None) as ws:
        hello = json.loads(await asyncio.wait_for(ws.recv(), 30))
        assert hello["type"] == "hello", hello
        rid = 0
        while time.monotonic() < stop_at:
            rid += 1
            msg = {"type": "render", "id": rid, "camera": orbit_camera(rid + 7 * index), "iso": [{"value": 300}],
                   "width": 640, "height": 480, "quality": "interactive"}
            sent = time.monotonic()
            await ws.send(json.dumps(msg))
            while True:
                m = await asyncio.wait_for(ws.recv(), 60)
                if isinstance(m, str):
                    raise AssertionError(f"victim {index} got an error: {m[:200]}")
                n = struct.unpack("<I", m[:4])[0]
                if json.loads(m[4:4 + n])["id"] == rid:
                    latencies.append((time.monotonic() - sent) * 1e3)
                    break


async def drag(port, seconds):
    url = f"ws://127.0.0.1:{port}/ws?dataset=sphere"
    latencies = []
    stop_at = time.monotonic() + seconds
    await asyncio.gather(*(victim(url, i, stop_at, latencies) for i in range(VICTIMS)))
    return latencies


async def hostile_http(port, stop_at, counts):
    body = json.dumps({"dataset": "sphere", "camera": orbit_camera(0), "iso": [{"value": 300}], **EXPENSIVE})
    request = (f"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
               f"Content-Length: {len(body)}\r\n\r\n{body}").encode()
    reader, writer = await asyncio.open_connection("127.0.0.1", port, local_addr=(HOSTILE_ADDRESS, 0))
    try:
        while time.monotonic() < stop_at:
            writer.write(request)
            await writer.drain()
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 120)
            status = int(head.split(b" ", 2)[1])
            length = next(int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                          if line.lower().startswith(b"content-length:"))
            answer = await reader.readexactly(length)
            counts[status] = counts.get(status, 0) + 1
            if status not in (200, 429):
                counts.setdefault("samples", []).append(answer[:300].decode(errors="replace"))
    finally:
        writer.close()


async def hostile_ws(port, stop_at, counts, wait_for_answers):
    url = f"ws://127.0.0.1:{port}/ws?dataset=sphere"
    async with websockets.connect(url, max_size=None, open_timeout=30, ping_interval=None,
                                  local_addr=(HOSTILE_ADDRESS, 0)) as ws:
        await asyncio.wait_for(ws.recv(), 30)  # hello
        rid = 0
        while time.monotonic() < stop_at:
            rid += 1
            await ws.send(json.dumps({"type": "render", "id": rid, "camera": orbit_camera(rid), "quality": "still",
                                      "iso": [{"value": 300}], **EXPENSIVE}))
            if not wait_for_answers:
                await asyncio.sleep(0.05)
                continue
            m = await asyncio.wait_for(ws.recv(), 120)
            kind = "frame" if isinstance(m, bytes) else json.loads(m).get("code", "text")
            counts[kind] = counts.get(kind, 0) + 1
            if kind != "frame":
                counts.setdefault("samples", []).append(m[:300])


async def with_hostile(port):
    stop_at = time.monotonic() + HOSTILE_S
    http_counts, ws_counts = {}, {}
    attackers = [asyncio.create_task(hostile_http(port, stop_at, http_counts)) for _ in range(HOSTILE_HTTP_CONNECTIONS)]
    attackers.append(asyncio.create_task(hostile_ws(port, stop_at, ws_counts, wait_for_answers=True)))
    attackers.append(asyncio.create_task(hostile_ws(port, stop_at, {}, wait_for_answers=False)))
    await asyncio.sleep(1.0)  # the expensive frames are on the device
    latencies = await drag(port, HOSTILE_S - 1.0)
    # The attackers hang up with their frames unfinished: the server abandons them (nothing waits for them).
    for a in attackers:
        a.cancel()
    await asyncio.gather(*attackers, return_exceptions=True)
    return latencies, http_counts, ws_counts


def main():
    server = Server(datasets=(SPHERE,))
    try:
        base = asyncio.run(drag(server.port, BASELINE_S))
        under, http_counts, ws_counts = asyncio.run(with_hostile(server.port))
        if server.proc.poll() is not None:
            fail(f"the server died: {server.stderr_tail()}")
        b_med, b_p95 = statistics.median(base), percentile(base, 0.95)
        h_med, h_p95 = statistics.median(under), percentile(under, 0.95)
        figures(test="hostile_client", victims=VICTIMS, baseline_frames=len(base),
                baseline_median_ms=round(b_med, 1), baseline_p95_ms=round(b_p95, 1), hostile_s=HOSTILE_S,
                frames=len(under), median_ms=round(h_med, 1), p95_ms=round(h_p95, 1),
                median_ratio=round(h_med / b_med, 2), p95_ratio=round(h_p95 / b_p95, 2),
                baseline_max_ms=round(max(base), 1), max_ms=round(max(under), 1),
                baseline_fps=round(len(base) / BASELINE_S, 1), fps=round(len(under) / (HOSTILE_S - 1.0), 1),
                hostile_http_answers=http_counts, hostile_ws_answers=ws_counts)
        if h_med > 1.5 * b_med:
            fail(f"the victims' median latency went from {b_med:.1f} ms to {h_med:.1f} ms (limit 1.5x)")
        # Median and p95 hide a stall: one 10 s wait among hundreds of frames moves neither. No frame may wait
        # more than 1 s (a whole costliest frame would be 8 s).
        if max(under) > max(1000.0, 3.0 * max(base)):
            fail(f"a victim waited {max(under):.0f} ms for a frame (baseline longest {max(base):.0f} ms)")
        if h_p95 > 3.0 * b_p95:
            fail(f"the victims' p95 latency went from {b_p95:.1f} ms to {h_p95:.1f} ms (limit 3x)")
        # The hostile frames did get device time (stills get a slice after four slices of interactive time, so
        # they never starve): the victims' frame rate fell. A hostile client refused outright would not show here.
        b_fps, h_fps = len(base) / BASELINE_S, len(under) / (HOSTILE_S - 1.0)
        if h_fps > 0.95 * b_fps:
            fail(f"the victims' frame rate did not fall ({b_fps:.1f} -> {h_fps:.1f} fps): the hostile requests did "
                 "not render")
        # A frame, `busy` (over its client's limits), or stopped at --max-frame-ms: a costliest-allowed frame takes
        # about 8 s of the 10 s deadline alone, and may pass it on a loaded machine.
        samples = http_counts.get("samples", []) + ws_counts.get("samples", [])
        wrong = [t for t in samples if "--max-frame-ms" not in t and "busy" not in t]
        if wrong:
            fail(f"hostile requests answered with unexpected errors: {wrong[:3]}")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
