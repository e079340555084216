#!/usr/bin/python3
"""A client that sends stills without waiting for them, against a real `isowave serve` ($ISOWAVE_BIN): latest wins
and one frame in flight per session keep the server's memory flat while it floods, and another session's
interactive frames hold their latency. Also: a 16 MP still's buffers are not kept in the frame pool, a `cancel`
drops a request still waiting for its build, and /metrics counts each error once and frames when written."""
import asyncio
import json
import os
import statistics
import struct
import sys
import time
import unittest

import websockets

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import NEAR_CAMERA, SPHERE, SPHERE_CAMERA, Server  # noqa: E402


async def victim(url, seconds):
    latencies = []
    async with websockets.connect(url, max_size=None, ping_interval=None) as ws:
        await ws.recv()  # hello
        stop_at, rid = time.monotonic() + seconds, 0
        while time.monotonic() < stop_at:
            rid += 1
            if latencies:  # at most 100 requests a second: under the session's rate limit (120), not `busy`
                await asyncio.sleep(max(0.0, 0.010 - latencies[-1] / 1e3))
            sent = time.monotonic()
            await ws.send(json.dumps({"type": "render", "id": rid, "camera": SPHERE_CAMERA, "iso": [{"value": 300}],
                                      "width": 320, "height": 240, "quality": "interactive"}))
            while True:
                m = await asyncio.wait_for(ws.recv(), 30)
                if isinstance(m, str):
                    raise AssertionError(f"the victim got an error: {m[:300]}")
                if json.loads(m[4:4 + struct.unpack("<I", m[:4])[0]])["id"] == rid:
                    latencies.append((time.monotonic() - sent) * 1e3)
                    break
    return latencies


async def flooder(url, stop_at, counts):
    async with websockets.connect(url, max_size=None, ping_interval=None) as ws:
        await ws.recv()  # hello

        async def read():
            while True:
                m = await ws.recv()
                counts["frames" if isinstance(m, bytes) else "texts"] += 1
        reader = asyncio.create_task(read())
        rid = 0
        while time.monotonic() < stop_at:
            rid += 1
            # 1024² stills of a near view, a new one every 10 ms (under the 120 a second rate limit)
            await ws.send(json.dumps({"type": "render", "id": rid, "camera": NEAR_CAMERA, "iso": [{"value": 300}],
                                      "width": 1024, "height": 1024, "quality": "still",
                                      "jpeg_quality": 95}))
            counts["sent"] += 1
            await asyncio.sleep(0.01)
        reader.cancel()


class FloodingClientTest(unittest.TestCase):
    def test_a_flood_of_stills_keeps_memory_flat_and_another_sessions_latency(self):
        with Server(datasets=(SPHERE,)) as server:
            url = f"ws://127.0.0.1:{server.port}/ws?dataset=sphere"
            base = asyncio.run(victim(url, 4.0))
            counts = {"sent": 0, "frames": 0, "texts": 0}
            rss = []

            async def flood_phase():
                stop_at = time.monotonic() + 10.0
                flood = asyncio.create_task(flooder(url, stop_at, counts))

                async def sample():
                    while time.monotonic() < stop_at:
                        rss.append(server.rss_kib())
                        await asyncio.sleep(0.25)
                sampler = asyncio.create_task(sample())
                await asyncio.sleep(1.0)  # the flood is on: its first frames have made the buffers
                under = await victim(url, 8.0)
                await flood
                await sampler
                return under
            under = asyncio.run(flood_phase())
            b, u = statistics.median(base), statistics.median(under)
            warm = rss[len(rss) // 4]
            growth_mib = (max(rss[len(rss) // 4:]) - warm) / 1024
            print(f"\nflood: {counts['sent']} stills sent, {counts['frames']} frames back; victim median "
                  f"{b:.1f} -> {u:.1f} ms; RSS {warm / 1024:.1f} MiB after warm-up, +{growth_mib:.1f} MiB max",
                  file=sys.stderr)
            self.assertGreater(counts["frames"], 0, "the flooder got frames (stills are never starved)")
            self.assertLess(counts["frames"], counts["sent"] / 3, "latest wins: most of the flood is never rendered")
            self.assertLess(growth_mib, 16, "RSS grew while the client flooded")
            # The design bound: one slice of --slice-ms (20) beyond the baseline, with 1.5x for the noise.
            self.assertLess(u, 1.5 * b + 20, "the other session's interactive frames waited more than a slice")


class MemoryTest(unittest.TestCase):
    def setUp(self):
        # Under ASan (deploy/sanitize.sh) freed memory waits in a 256 MB quarantine and RSS would not fall: the
        # server started here returns what it frees at once, as the plain build does.
        self.asan = os.environ.get("ASAN_OPTIONS")
        if self.asan is not None:
            os.environ["ASAN_OPTIONS"] = self.asan + ":quarantine_size_mb=0:thread_local_quarantine_size_kb=0"

    def tearDown(self):
        if self.asan is not None:
            os.environ["ASAN_OPTIONS"] = self.asan

    def test_a_16_mp_still_does_not_stay_in_the_frame_pool(self):
        # No deadline: under the sanitizers a 16 MP frame takes longer than the default 10 s.
        with Server("--max-frame-ms", "0", datasets=(SPHERE,)) as server:
            small = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 256,
                     "height": 256}
            for _ in range(3):
                self.assertEqual(server.http("POST", "/api/render", json.dumps(small))[0], 200)
            before = server.rss_kib()
            big = dict(small, width=4096, height=4096)  # 48 MiB of RGB
            status, _, body = server.http("POST", "/api/render", json.dumps(big), timeout=120)
            self.assertEqual(status, 200, body[:200])
            for _ in range(3):  # later frames take pooled buffers: none may be the big one's
                self.assertEqual(server.http("POST", "/api/render", json.dumps(small))[0], 200)
            time.sleep(0.3)
            grown_mib = (server.rss_kib() - before) / 1024
            print(f"\nRSS after a 4096² still and 3 small ones: +{grown_mib:.1f} MiB", file=sys.stderr)
            self.assertLess(grown_mib, 24, "the 16 MP frame's buffers stayed resident")


class CancelTest(unittest.TestCase):
    def test_cancel_drops_a_request_still_waiting_for_its_build(self):
        # Not preloaded, and no isovalue: the request waits for the build (which gives the suggested isovalue).
        with Server(datasets=("big=synth:sphere:160",), log_level="info") as server:
            async def run():
                async with websockets.connect(f"ws://127.0.0.1:{server.port}/ws?dataset=big",
                                              max_size=None) as ws:
                    await ws.recv()  # hello
                    await ws.send(json.dumps({"type": "render", "id": 1, "camera": SPHERE_CAMERA, "width": 64,
                                              "height": 48, "quality": "still"}))
                    await ws.send(json.dumps({"type": "cancel"}))
                    deadline = time.monotonic() + 60
                    while "build done: big" not in server.stderr_tail(20000):
                        self.assertLess(time.monotonic(), deadline, "the build never ended")
                        await asyncio.sleep(0.05)
                    try:
                        m = await asyncio.wait_for(ws.recv(), 1.5)
                        self.fail(f"a cancelled request was answered: {m[:100]!r}")
                    except asyncio.TimeoutError:
                        pass
            asyncio.run(run())


class MetricsTest(unittest.TestCase):
    def test_an_error_from_the_scheduler_is_counted_once_and_frames_when_written(self):
        with Server(datasets=(SPHERE,)) as server:
            before = server.metrics()

            async def run():
                async with websockets.connect(f"ws://127.0.0.1:{server.port}/ws?dataset=sphere",
                                              max_size=None) as ws:
                    await ws.recv()  # hello
                    # Over --max-frame-cost: refused by the scheduler, answered by the session.
                    await ws.send(json.dumps({"type": "render", "id": 1, "camera": SPHERE_CAMERA,
                                              "iso": [{"value": 300}], "roots": "march", "march_step": 1 / 64,
                                              "precision": "double", "culling": False, "width": 4096,
                                              "height": 4096, "quality": "still"}))
                    err = json.loads(await asyncio.wait_for(ws.recv(), 30))
                    self.assertEqual(err["code"], "too_large")
                    await ws.send(json.dumps({"type": "render", "id": 2, "camera": SPHERE_CAMERA,
                                              "iso": [{"value": 300}], "width": 64, "height": 48,
                                              "quality": "still"}))
                    self.assertIsInstance(await asyncio.wait_for(ws.recv(), 30), bytes)
            asyncio.run(run())
            time.sleep(0.2)
            after = server.metrics()
            key = 'isowave_errors_total{code="too_large"}'
            self.assertEqual(after.get(key, 0) - before.get(key, 0), 1, "one error, counted once")
            frames = 'isowave_frames_total{quality="still"}'
            self.assertEqual(after.get(frames, 0) - before.get(frames, 0), 1, "one frame written")


if __name__ == "__main__":
    unittest.main()
