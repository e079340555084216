#!/usr/bin/python3
"""Soak: 64 WebSocket sessions (the default --max-sessions), from 4 client addresses (127.0.0.2-5, 16 each: the
default --max-sessions-per-client), each sending interactive renders in a closed loop (the
next request when its frame arrives) for RELIABILITY_SOAK_S seconds (60 by default). Passes when no session saw an
error or a close, every session got frames, and the server's RSS after the warm-up (the first third of the run,
at least 5 s) grew by at most 5%."""
import asyncio
import json
import os
import struct
import sys
import time

import websockets

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import Server, figures, render_msg, fail  # noqa: E402

SESSIONS = int(os.environ.get("RELIABILITY_SOAK_SESSIONS", "64"))
SECONDS = float(os.environ.get("RELIABILITY_SOAK_S", "60"))
MAX_GROWTH = 0.05


CLIENT_ADDRESSES = 4


def client_address(index):
    """The source address of session `index`: any of 127.0.0.0/8 can be bound, so four clients share the load."""
    return f"127.0.0.{2 + index % CLIENT_ADDRESSES}"


async def session(url, index, stop_at, stats):
    frames = errors = 0
    async with websockets.connect(url, max_size=None, open_timeout=30, ping_interval=None,
                                  local_addr=(client_address(index), 0)) as ws:
        hello = json.loads(await asyncio.wait_for(ws.recv(), 30))
        assert hello["type"] == "hello", hello
        rid = 0
        while time.monotonic() < stop_at:
            rid += 1
            # A slowly turning camera and isovalue, as a dragging user would send.
            await ws.send(render_msg(rid, iso=250.0 + (rid + index) % 100, width=320, height=240,
                                     quality="interactive"))
            while True:
                m = await asyncio.wait_for(ws.recv(), 30)
                if isinstance(m, bytes):
                    n = struct.unpack("<I", m[:4])[0]
                    h = json.loads(m[4:4 + n])
                    if h["id"] == rid:
                        frames += 1
                        break
                    # A still follow-up of an older id: fine, ignore.
                else:
                    errors += 1
                    stats["error_samples"].append(m[:200])
                    break
    stats["frames"][index] = frames
    stats["errors"][index] = errors


async def run(server):
    url = f"ws://127.0.0.1:{server.port}/ws?dataset=sphere"
    t0 = time.monotonic()
    stop_at = t0 + SECONDS
    stats = {"frames": [0] * SESSIONS, "errors": [0] * SESSIONS, "error_samples": []}
    tasks = [asyncio.create_task(session(url, i, stop_at, stats)) for i in range(SESSIONS)]
    warm_s = max(5.0, SECONDS / 3)
    rss = {"warm": None, "max_after_warm": 0, "end": None, "start": server.rss_kib()}
    # Sample RSS once a second while the sessions run (bounded by the run's length).
    while time.monotonic() < stop_at:
        await asyncio.sleep(1.0)
        r = server.rss_kib()
        if rss["warm"] is None and time.monotonic() - t0 >= warm_s:
            rss["warm"] = r
        elif rss["warm"] is not None:
            rss["max_after_warm"] = max(rss["max_after_warm"], r)
    results = await asyncio.wait_for(asyncio.gather(*tasks, return_exceptions=True), 60)
    rss["end"] = server.rss_kib()
    return stats, rss, results, time.monotonic() - t0


def main():
    server = Server()
    try:
        stats, rss, results, elapsed = asyncio.run(run(server))
        sessions_metric = server.wait_metric("isowave_sessions", 0.0, timeout=10)
        alive = server.proc.poll() is None
        exceptions = [repr(r) for r in results if isinstance(r, BaseException)]
        growth = (max(rss["end"], rss["max_after_warm"]) - rss["warm"]) / rss["warm"]
        frames = sum(stats["frames"])
        figures(test="soak", sessions=SESSIONS, seconds=round(elapsed, 1), frames=frames,
                fps_total=round(frames / elapsed, 1), min_session_frames=min(stats["frames"]),
                errors=sum(stats["errors"]), exceptions=len(exceptions), rss_start_kib=rss["start"],
                rss_warm_kib=rss["warm"], rss_end_kib=rss["end"], rss_max_after_warm_kib=rss["max_after_warm"],
                rss_growth=round(growth, 4))
        if not alive:
            fail(f"the server died: {server.stderr_tail()}")
        if exceptions:
            fail(f"{len(exceptions)} sessions failed, e.g. {exceptions[0]}")
        if sum(stats["errors"]):
            fail(f"{sum(stats['errors'])} error messages, e.g. {stats['error_samples'][:3]}")
        if min(stats["frames"]) == 0:
            fail("a session got no frame")
        if growth > MAX_GROWTH:
            fail(f"RSS grew by {growth:.1%} after the warm-up (limit {MAX_GROWTH:.0%})")
        if sessions_metric != 0:
            fail(f"isowave_sessions is {sessions_metric} after every client left")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
