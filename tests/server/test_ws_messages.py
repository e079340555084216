#!/usr/bin/python3
"""Live tests of what the C++ suite leaves out: WebSocket pick, stats and cancel, the Origin check, the request
rate limit, the session limit and the choice of backend. Each test starts its own `isowave serve` ($ISOWAVE_BIN) on 127.0.0.1 and stops
it in tearDown, also when the test fails."""
import asyncio
import json
import os
import struct
import subprocess
import sys
import time
import unittest

import websockets

# One server launcher for the Python suites: the reliability tests' (SIGTERM, wait, SIGKILL in every case).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import BIN, SPHERE, Server, render_msg  # noqa: E402


class ServerCase(unittest.TestCase):
    extra_args = ()

    def setUp(self):
        self.server = Server(*self.extra_args, datasets=(SPHERE,))
        self.port = self.server.port
        self.ws_url = f"ws://127.0.0.1:{self.port}/ws"

    def tearDown(self):
        self.server.stop()

    def run_async(self, coro):
        return asyncio.run(asyncio.wait_for(coro, 60))


async def receive(ws, timeout=10.0):
    """The next message: ("frame", header) or ("text", json)."""
    m = await asyncio.wait_for(ws.recv(), timeout)
    if isinstance(m, bytes):
        n = struct.unpack("<I", m[:4])[0]
        return "frame", json.loads(m[4:4 + n])
    return "text", json.loads(m)


async def until(ws, pred, timeout=10.0):
    end = time.monotonic() + timeout
    while True:
        left = end - time.monotonic()
        if left <= 0:
            raise AssertionError("timed out waiting for a message")
        kind, msg = await receive(ws, left)
        if pred(kind, msg):
            return msg


def render(id_, iso=300.0, width=160, height=120, quality="still", **extra):
    return render_msg(id_, iso=iso, width=width, height=height, quality=quality, **extra)


class MessagesTest(ServerCase):
    def test_pick_after_a_frame_hits_the_isosurface(self):
        async def go():
            async with websockets.connect(self.ws_url, max_size=None) as ws:
                await until(ws, lambda k, m: k == "text" and m["type"] == "hello")
                await ws.send(json.dumps({"type": "pick", "id": 1, "x": 80, "y": 60}))
                err = await until(ws, lambda k, m: k == "text")
                self.assertEqual(err["type"], "error", "a pick before any frame is refused")
                self.assertEqual(err["code"], "bad_request")
                await ws.send(render(2, iso=300.0))
                await until(ws, lambda k, m: k == "frame" and m["id"] == 2)
                await ws.send(json.dumps({"type": "pick", "id": 3, "x": 80, "y": 60}))
                p = await until(ws, lambda k, m: k == "text" and m.get("id") == 3)
                self.assertEqual(p["type"], "pick")
                self.assertTrue(p["hit"])
                self.assertAlmostEqual(p["value"], 300.0, delta=1e-3)
                self.assertEqual(p["surface"], 0)
                # The sphere |x − c|² = 300 about c = (23.5, 23.5, 23.5): the hit lies on it.
                r2 = sum((v - 23.5) ** 2 for v in p["voxel"])
                self.assertAlmostEqual(r2, 300.0, delta=0.05)
                await ws.send(json.dumps({"type": "pick", "id": 4, "x": 0, "y": 0}))
                miss = await until(ws, lambda k, m: k == "text" and m.get("id") == 4)
                self.assertFalse(miss["hit"], "the corner ray misses the sphere")
                # A pixel outside the 160×120 frame: the error names the coordinate that is off.
                for id_, x, y, field in ((5, 10, 500, "y"), (6, 500, 10, "x")):
                    await ws.send(json.dumps({"type": "pick", "id": id_, "x": x, "y": y}))
                    err = await until(ws, lambda k, m, i=id_: k == "text" and m.get("id") == i)
                    self.assertEqual((err["type"], err["code"], err.get("field")), ("error", "bad_request", field))
        self.run_async(go())

    def test_stats_count_frames_and_dropped_requests(self):
        async def go():
            async with websockets.connect(self.ws_url, max_size=None) as ws:
                await until(ws, lambda k, m: k == "text" and m["type"] == "hello")
                for i in range(1, 11):
                    await ws.send(render(i, iso=250.0 + i, width=320, height=240))
                await until(ws, lambda k, m: k == "frame" and m["id"] == 10)
                await ws.send(json.dumps({"type": "stats", "id": 99}))
                st = await until(ws, lambda k, m: k == "text" and m.get("id") == 99)
                self.assertEqual(st["type"], "stats")
                self.assertGreaterEqual(st["frames"], 1)
                self.assertEqual(st["frames"] + st["dropped"], 10, "every request is either answered or dropped")
                self.assertGreater(st["dropped"], 0, "ten requests at once cannot all be rendered")
                self.assertGreater(st["bytes_sent"], 0)
        self.run_async(go())

    def test_cancel_drops_the_pending_frame_and_the_session_carries_on(self):
        async def go():
            async with websockets.connect(self.ws_url, max_size=None) as ws:
                await until(ws, lambda k, m: k == "text" and m["type"] == "hello")
                # A slow frame on the device, a second one pending, then cancel: the pending one is dropped.
                await ws.send(render(1, width=2048, height=2048, precision="double"))
                await ws.send(render(2, width=2048, height=2048, precision="double"))
                await ws.send(json.dumps({"type": "cancel", "id": 3}))
                seen = []
                try:
                    while True:
                        kind, msg = await receive(ws, 3.0)
                        if kind == "frame":
                            seen.append(msg["id"])
                except asyncio.TimeoutError:
                    pass
                self.assertNotIn(2, seen, "the pending request was cancelled")
                await ws.send(render(4))
                await until(ws, lambda k, m: k == "frame" and m["id"] == 4)
        self.run_async(go())


class OriginTest(ServerCase):
    def test_other_origins_are_refused_and_the_own_host_is_allowed(self):
        async def go():
            with self.assertRaises(websockets.exceptions.InvalidStatusCode) as refused:
                async with websockets.connect(self.ws_url, origin="http://evil.example"):
                    pass
            self.assertEqual(refused.exception.status_code, 403)
            async with websockets.connect(self.ws_url, origin=f"http://127.0.0.1:{self.port}") as ws:
                await until(ws, lambda k, m: k == "text" and m["type"] == "hello")
        self.run_async(go())


class RateLimitTest(ServerCase):
    extra_args = ("--max-request-rate", "5")

    def test_requests_over_the_rate_are_busy(self):
        async def go():
            async with websockets.connect(self.ws_url, max_size=None) as ws:
                await until(ws, lambda k, m: k == "text" and m["type"] == "hello")
                for i in range(1, 21):
                    await ws.send(render(i))
                busy = 0
                try:
                    while True:
                        kind, msg = await receive(ws, 2.0)
                        if kind == "text" and msg.get("code") == "busy":
                            busy += 1
                except asyncio.TimeoutError:
                    pass
                self.assertGreaterEqual(busy, 10, "20 requests against a burst of 5 are mostly refused")
        self.run_async(go())


class SessionLimitTest(ServerCase):
    extra_args = ("--max-sessions", "2", "--io-threads", "4")

    def test_a_burst_of_upgrades_gets_no_more_sessions_than_the_limit(self):
        # Twelve upgrades sent at once, before any handshake is answered: the limit holds for all of them.
        import socket
        req = (f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()
        socks = [socket.create_connection(("127.0.0.1", self.port), timeout=10) for _ in range(12)]
        try:
            for s in socks:
                s.sendall(req)
            statuses = [int(s.recv(4096).split(b" ")[1]) for s in socks]
        finally:
            for s in socks:
                s.close()
        self.assertEqual(statuses.count(101), 2, statuses)
        self.assertEqual(statuses.count(503), 10, statuses)
        # The slots come back when those sessions end.
        async def again():
            for _ in range(50):
                try:
                    async with websockets.connect(self.ws_url) as a, websockets.connect(self.ws_url) as b:
                        await until(a, lambda k, m: k == "text" and m["type"] == "hello")
                        await until(b, lambda k, m: k == "text" and m["type"] == "hello")
                        return
                except websockets.exceptions.InvalidStatusCode:
                    await asyncio.sleep(0.05)
            self.fail("the burst's slots were never given back")
        self.run_async(again())

    def test_a_third_session_is_refused_with_503(self):
        async def go():
            async with websockets.connect(self.ws_url) as a, websockets.connect(self.ws_url) as b:
                await until(a, lambda k, m: k == "text" and m["type"] == "hello")
                await until(b, lambda k, m: k == "text" and m["type"] == "hello")
                with self.assertRaises(websockets.exceptions.InvalidStatusCode) as refused:
                    async with websockets.connect(self.ws_url):
                        pass
                self.assertEqual(refused.exception.status_code, 503)
            # Both closed: a new session is welcome again.
            for _ in range(50):
                try:
                    async with websockets.connect(self.ws_url) as c:
                        await until(c, lambda k, m: k == "text" and m["type"] == "hello")
                        return
                except websockets.exceptions.InvalidStatusCode:
                    await asyncio.sleep(0.05)
            self.fail("sessions were not released after closing")
        self.run_async(go())


class BackendChoiceTest(unittest.TestCase):
    """--backend cuda without a usable GPU exits at once with the reason; auto falls back to the CPU with a
    warning (on a machine with a GPU both use it, so the test is skipped there)."""

    def setUp(self):
        backends = json.loads(subprocess.run([BIN, "info", "--backends", "--json"], check=True,
                                             capture_output=True, text=True).stdout)
        self.cuda = next(b for b in backends if b["name"] == "cuda")
        if self.cuda["available"]:
            self.skipTest("a CUDA device is available here")

    def test_cuda_without_a_device_is_a_clear_error(self):
        r = subprocess.run([BIN, "serve", "--listen", "127.0.0.1:0", "--backend", "cuda", "--dataset",
                            SPHERE], capture_output=True, text=True, timeout=30)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("--backend cuda", r.stderr)
        self.assertIn(self.cuda["why"], r.stderr)

    def test_auto_falls_back_to_the_cpu_with_a_warning(self):
        server = Server("--backend", "auto", datasets=(SPHERE,), log_level="info")
        try:
            with open(server.stderr_path) as f:
                log = f.read()
            self.assertIn("rendering on the CPU", log)
            hello = asyncio.run(self.hello(server.port))
            self.assertTrue(hello["backends"][0].startswith("cpu"), hello)
        finally:
            server.stop()

    @staticmethod
    async def hello(port):
        async with websockets.connect(f"ws://127.0.0.1:{port}/ws") as ws:
            return json.loads(await asyncio.wait_for(ws.recv(), 10))


class GpuBudgetFlagTest(unittest.TestCase):
    """A GPU memory budget that is no size is refused before anything starts, naming the flag."""

    def test_a_bad_budget_names_the_flag(self):
        for bad in ("0", "lots"):
            r = subprocess.run([BIN, "serve", "--listen", "127.0.0.1:0", "--backend", "cpu", "--gpu-memory-budget",
                                bad, "--dataset", SPHERE], capture_output=True, text=True, timeout=30)
            self.assertNotEqual(r.returncode, 0, bad)
            self.assertIn("--gpu-memory-budget", r.stderr, bad)


if __name__ == "__main__":
    unittest.main()
